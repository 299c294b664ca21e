// The measurement models behind one interface, as plugins/opencl/kernels/measure.cl: range-bearing points
// (CAMERA 0, LD = 2) or the camera's inverse-depth landmarks (CAMERA 1, LD = LA = 3). For shaders that declare
// lm_mean, lm_cov and lm_anchor (define LM_WRITABLE where they are writable, for store_lm).
//
//   meas_jacobians(x, y, th, l, z, Hs, Hm)   z_hat, H_s = dh/ds (2x3) and H_m = dh/dmu (2xLD), row-major
//   meas_innovation(z0, z1, z)               z - z_hat, with the bearing wrapped (range-bearing)
//   meas_sees(x, y, th, l)                   whether the landmark is expected in view from the pose
//   meas_initialize(x, y, th, z0, z1, l)     FB4: mean, covariance and anchor of a new landmark

#define LA1 (LA > 0 ? LA : 1)
struct Landmark {
    float mu[LD];
    float C[LD * LD];
    float a[LA1];
};

Landmark load_lm(int m, int j) {
    Landmark l;
    for (int i = 0; i < LD; ++i) l.mu[i] = AT(lm_mean, LD * j + i);
    for (int i = 0; i < LD * LD; ++i) l.C[i] = AT(lm_cov, LD * LD * j + i);
    for (int i = 0; i < LA1; ++i) l.a[i] = LA > 0 ? AT(lm_anchor, LA * j + i) : 0.0;
    return l;
}

#ifdef LM_WRITABLE
// the mean and covariance (FB3's update; FB4 writes the anchor too)
void store_lm(int m, int j, Landmark l) {
    for (int i = 0; i < LD; ++i) AT(lm_mean, LD * j + i) = l.mu[i];
    for (int i = 0; i < LD * LD; ++i) AT(lm_cov, LD * LD * j + i) = l.C[i];
}
#endif

// H C H^T (symmetric 2x2 as o.x, o.y, o.z) of H (2 x LD) and C (LD x LD)
vec3 quad_lm(float H[2 * LD], float C[LD * LD]) {
    vec3 o = vec3(0.0);
    for (int i = 0; i < LD; ++i) {
        float t0 = 0.0, t1 = 0.0;
        for (int k = 0; k < LD; ++k) { t0 += H[k] * C[k * LD + i]; t1 += H[LD + k] * C[k * LD + i]; }
        o += vec3(t0 * H[i], t0 * H[LD + i], t1 * H[LD + i]);
    }
    return o;
}

#if CAMERA
// R_cw d at heading th (c, s = cos, sin of th + CAM_YAW): R_cw = (Rz Mnt)^T, so R_cw d = Mnt^T (Rz^T d)
vec3 cam_rot(float c, float s, vec3 d) {
    float e0 = c * d.x + s * d.y, e1 = c * d.y - s * d.x, e2 = d.z;
    return vec3(MNT00 * e0 + MNT10 * e1 + MNT20 * e2, MNT01 * e0 + MNT11 * e1 + MNT21 * e2,
                MNT02 * e0 + MNT12 * e1 + MNT22 * e2);
}

vec3 cam_position(float x, float y, float th) {
    float c = cos(th), s = sin(th);
    return vec3(x + CAM_X * c - CAM_Y * s, y + CAM_X * s + CAM_Y * c, CAM_H);
}

// h_c = R_cw (rho (a - c) + m), with d = rho (a - c) + m and a - c for the Jacobians
vec3 cam_direction(float x, float y, float th, Landmark l, out vec3 d, out vec3 ac) {
    float cp = cos(l.mu[1]);
    ac = vec3(l.a[0], l.a[1], l.a[2]) - cam_position(x, y, th);
    d = l.mu[2] * ac + vec3(cp * cos(l.mu[0]), cp * sin(l.mu[0]), sin(l.mu[1]));
    return cam_rot(cos(th + CAM_YAW), sin(th + CAM_YAW), d);
}

void meas_jacobians(float x, float y, float th, Landmark l, out vec2 z, out float Hs[6], out float Hm[2 * LD]) {
    vec3 d, ac;
    vec3 hc = cam_direction(x, y, th, l, d, ac);
    float c = cos(th + CAM_YAW), s = sin(th + CAM_YAW), c0 = cos(th), s0 = sin(th), rho = l.mu[2];
    float iz = 1.0 / hc.z;
    z = vec2(CU + FKU * hc.x * iz, CV + FKV * hc.y * iz);
    vec3 p0 = vec3(FKU * iz, 0.0, -FKU * hc.x * iz * iz), p1 = vec3(0.0, FKV * iz, -FKV * hc.y * iz * iz);
    vec3 dc = vec3(-CAM_X * s0 - CAM_Y * c0, CAM_X * c0 - CAM_Y * s0, 0.0);
    vec3 D0 = cam_rot(c, s, vec3(-rho, 0.0, 0.0)), D1 = cam_rot(c, s, vec3(0.0, -rho, 0.0));
    vec3 D2 = cam_rot(c, s, vec3(d.y, -d.x, 0.0) - rho * dc);
    Hs = float[6](dot(p0, D0), dot(p0, D1), dot(p0, D2), dot(p1, D0), dot(p1, D1), dot(p1, D2));
    float ct = cos(l.mu[0]), st = sin(l.mu[0]), cp = cos(l.mu[1]), sp = sin(l.mu[1]);
    vec3 M0 = cam_rot(c, s, vec3(-cp * st, cp * ct, 0.0)), M1 = cam_rot(c, s, vec3(-sp * ct, -sp * st, cp));
    vec3 M2 = cam_rot(c, s, ac);
    Hm = float[6](dot(p0, M0), dot(p0, M1), dot(p0, M2), dot(p1, M0), dot(p1, M1), dot(p1, M2));
}

vec2 meas_innovation(float z0, float z1, vec2 z) { return vec2(z0, z1) - z; }

bool meas_sees(float x, float y, float th, Landmark l) {
    vec3 d, ac;
    vec3 hc = cam_direction(x, y, th, l, d, ac);
    if (!(hc.z > 0.0)) return false;
    float u = CU + FKU * hc.x / hc.z, v = CV + FKV * hc.y / hc.z;
    return u >= 0.0 && u < WIDTH_PX && v >= 0.0 && v < HEIGHT_PX && hc.z > MIN_DEPTH * l.mu[2];
}

void meas_initialize(float x, float y, float th, float z0, float z1, inout Landmark l) {
    float c = cos(th + CAM_YAW), s = sin(th + CAM_YAW);
    float u = (z0 - CU) / FKU, v = (z1 - CV) / FKV;
    vec3 w = vec3(MNT00 * u + MNT01 * v + MNT02, MNT10 * u + MNT11 * v + MNT12, MNT20 * u + MNT21 * v + MNT22);
    vec3 r = vec3(c * w.x - s * w.y, s * w.x + c * w.y, w.z);
    vec3 cu = vec3(c * MNT00 - s * MNT10, s * MNT00 + c * MNT10, MNT20) / FKU;
    vec3 cv = vec3(c * MNT01 - s * MNT11, s * MNT01 + c * MNT11, MNT21) / FKV;
    float q = r.x * r.x + r.y * r.y, sq = sqrt(q), n2 = q + r.z * r.z;
    l.mu[0] = atan(r.y, r.x);
    l.mu[1] = atan(r.z, sq);
    l.mu[2] = RHO0;
    vec3 g0 = vec3(-r.y / q, r.x / q, 0.0), g1 = vec3(-r.x * r.z, -r.y * r.z, q) / (sq * n2);
    float j00 = dot(g0, cu), j01 = dot(g0, cv), j10 = dot(g1, cu), j11 = dot(g1, cv);
    for (int i = 0; i < 9; ++i) l.C[i] = 0.0;
    l.C[0] = Q0 * (j00 * j00 + j01 * j01);
    l.C[1] = Q0 * (j00 * j10 + j01 * j11);
    l.C[3] = l.C[1];
    l.C[4] = Q0 * (j10 * j10 + j11 * j11);
    l.C[8] = SIGMA_RHO2;
    vec3 p = cam_position(x, y, th);
    l.a[0] = p.x; l.a[1] = p.y; l.a[2] = p.z;
}

#else  // range-bearing point landmarks
void meas_jacobians(float x, float y, float th, Landmark l, out vec2 z, out float Hs[6], out float Hm[2 * LD]) {
    float zr, zb;
    rb_terms(x, y, th, l.mu[0], l.mu[1], zr, zb, Hm, Hs);
    z = vec2(zr, zb);
}

vec2 meas_innovation(float z0, float z1, vec2 z) { return vec2(z0 - z.x, wrap(z1 - z.y)); }

bool meas_sees(float x, float y, float th, Landmark l) {
    float c = cos(th), s = sin(th);
    float dx = l.mu[0] - (x + OX * c - OY * s), dy = l.mu[1] - (y + OX * s + OY * c);
    float q = dx * dx + dy * dy;
    bool ok = q <= MAX_RANGE2 && q >= MIN_RANGE2;
#if LIMITED_FOV
    ok = ok && (dx * cos(th + YAW) + dy * sin(th + YAW) >= COS_HALF_FOV * sqrt(q));
#endif
    return ok;
}

// the inverse observation at the pose, covariance G Q G^T with G = [[c, -r s], [s, r c]]
void meas_initialize(float x, float y, float th, float r, float b, inout Landmark l) {
    float c0 = cos(th), s0 = sin(th), phi = th + YAW + b;
    float c = cos(phi), s = sin(phi);
    l.mu[0] = x + OX * c0 - OY * s0 + r * c;
    l.mu[1] = y + OX * s0 + OY * c0 + r * s;
    l.C[0] = c * c * Q0 + r * r * s * s * Q1;
    l.C[1] = c * s * Q0 - r * r * s * c * Q1;
    l.C[2] = l.C[1];
    l.C[3] = s * s * Q0 + r * r * c * c * Q1;
}
#endif
