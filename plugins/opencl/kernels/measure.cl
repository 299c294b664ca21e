// The measurement models (slamcore/models/range_bearing.py and camera.py) behind one interface, chosen at build
// time (CAMERA 0 or 1). A landmark is LD floats of EKF mean, an LD x LD covariance (row-major) and LA floats of
// anchor (the camera's first-view position; none for point landmarks). Slot j of particle m holds
// AT(lm_mean, LD * j + i), AT(lm_cov, LD * LD * j + i) and AT(lm_anchor, LA * j + i).
//
//   meas_jacobians(x, y, th, l, z, Hs, Hm)   z_hat (2), H_s = dh/ds (2x3) and H_m = dh/dmu (2xLD), row-major
//   meas_innovation(z0, z1, z, n)            z - z_hat, with the bearing wrapped (range-bearing)
//   meas_sees(x, y, th, l)                   whether the landmark is expected in view from the pose
//   meas_initialize(x, y, th, z0, z1, l)     FB4: mean, covariance and anchor of a new landmark

typedef struct {
    float mu[LD];
    float C[LD * LD];
    float a[LA > 0 ? LA : 1];
} landmark;

inline landmark load_lm(__global const float *lm_mean, __global const float *lm_cov,
                        __global const float *lm_anchor, int m, int j) {
    landmark l;
    for (int i = 0; i < LD; ++i) l.mu[i] = AT(lm_mean, LD * j + i);
    for (int i = 0; i < LD * LD; ++i) l.C[i] = AT(lm_cov, LD * LD * j + i);
    for (int i = 0; i < LA; ++i) l.a[i] = AT(lm_anchor, LA * j + i);
    return l;
}

// the mean and covariance (FB3's update; FB4 writes the anchor too)
inline void store_lm(__global float *lm_mean, __global float *lm_cov, int m, int j, const landmark *l) {
    for (int i = 0; i < LD; ++i) AT(lm_mean, LD * j + i) = l->mu[i];
    for (int i = 0; i < LD * LD; ++i) AT(lm_cov, LD * LD * j + i) = l->C[i];
}

// H C H^T (symmetric 2x2 as o[0], o[1], o[2]) of H (2 x LD) and C (LD x LD)
inline void quad_lm(const float *H, const float *C, float *o) {
    float t0[LD], t1[LD];
    for (int i = 0; i < LD; ++i) {
        t0[i] = 0.0f; t1[i] = 0.0f;
        for (int k = 0; k < LD; ++k) { t0[i] += H[k] * C[k * LD + i]; t1[i] += H[LD + k] * C[k * LD + i]; }
    }
    o[0] = 0.0f; o[1] = 0.0f; o[2] = 0.0f;
    for (int i = 0; i < LD; ++i) { o[0] += t0[i] * H[i]; o[1] += t0[i] * H[LD + i]; o[2] += t1[i] * H[LD + i]; }
}

#if CAMERA
// R_cw d at heading th (c, s = cos, sin of th + CAM_YAW): R_cw = (Rz Mnt)^T, so R_cw d = Mnt^T (Rz^T d)
inline float3 cam_rot(float c, float s, float3 d) {
    float e0 = c * d.x + s * d.y, e1 = c * d.y - s * d.x, e2 = d.z;
    return (float3)(MNT00 * e0 + MNT10 * e1 + MNT20 * e2, MNT01 * e0 + MNT11 * e1 + MNT21 * e2,
                    MNT02 * e0 + MNT12 * e1 + MNT22 * e2);
}

inline float3 cam_position(float x, float y, float th) {
    float c = cos(th), s = sin(th);
    return (float3)(x + CAM_X * c - CAM_Y * s, y + CAM_X * s + CAM_Y * c, CAM_H);
}

// h_c = R_cw (rho (a - c) + m), with d = rho (a - c) + m and a - c returned for the Jacobians
inline float3 cam_direction(float x, float y, float th, const landmark *l, float3 *d, float3 *ac) {
    float cp = cos(l->mu[1]);
    *ac = (float3)(l->a[0], l->a[1], l->a[2]) - cam_position(x, y, th);
    *d = l->mu[2] * *ac + (float3)(cp * cos(l->mu[0]), cp * sin(l->mu[0]), sin(l->mu[1]));
    return cam_rot(cos(th + CAM_YAW), sin(th + CAM_YAW), *d);
}

inline void meas_jacobians(float x, float y, float th, const landmark *l, float *z, float *Hs, float *Hm) {
    float3 d, ac;
    float3 hc = cam_direction(x, y, th, l, &d, &ac);
    float c = cos(th + CAM_YAW), s = sin(th + CAM_YAW), c0 = cos(th), s0 = sin(th), rho = l->mu[2];
    float iz = 1.0f / hc.z;
    z[0] = CU + FKU * hc.x * iz;
    z[1] = CV + FKV * hc.y * iz;
    // rows of d pixel / d h_c
    float3 p0 = (float3)(FKU * iz, 0.0f, -FKU * hc.x * iz * iz), p1 = (float3)(0.0f, FKV * iz, -FKV * hc.y * iz * iz);
    // d h_c / d s: x and y move the camera; theta moves it and turns R_cw (d R_cw / d th = -R_cw [e_z]x)
    float3 dc = (float3)(-CAM_X * s0 - CAM_Y * c0, CAM_X * c0 - CAM_Y * s0, 0.0f);
    float3 D0 = cam_rot(c, s, (float3)(-rho, 0.0f, 0.0f)), D1 = cam_rot(c, s, (float3)(0.0f, -rho, 0.0f));
    float3 D2 = cam_rot(c, s, (float3)(d.y, -d.x, 0.0f) - rho * dc);
    Hs[0] = dot(p0, D0); Hs[1] = dot(p0, D1); Hs[2] = dot(p0, D2);
    Hs[3] = dot(p1, D0); Hs[4] = dot(p1, D1); Hs[5] = dot(p1, D2);
    // d h_c / d mu: the ray turns with (theta_i, phi_i); rho scales (a - c)
    float ct = cos(l->mu[0]), st = sin(l->mu[0]), cp = cos(l->mu[1]), sp = sin(l->mu[1]);
    float3 M0 = cam_rot(c, s, (float3)(-cp * st, cp * ct, 0.0f)), M1 = cam_rot(c, s, (float3)(-sp * ct, -sp * st, cp));
    float3 M2 = cam_rot(c, s, ac);
    Hm[0] = dot(p0, M0); Hm[1] = dot(p0, M1); Hm[2] = dot(p0, M2);
    Hm[3] = dot(p1, M0); Hm[4] = dot(p1, M1); Hm[5] = dot(p1, M2);
}

inline void meas_innovation(float z0, float z1, const float *z, float *n) { n[0] = z0 - z[0]; n[1] = z1 - z[1]; }

inline bool meas_sees(float x, float y, float th, const landmark *l) {
    float3 d, ac;
    float3 hc = cam_direction(x, y, th, l, &d, &ac);
    if (!(hc.z > 0.0f)) return false;
    float u = CU + FKU * hc.x / hc.z, v = CV + FKV * hc.y / hc.z;
    return u >= 0.0f && u < WIDTH_PX && v >= 0.0f && v < HEIGHT_PX && hc.z > MIN_DEPTH * l->mu[2];
}

// the pixel's ray in the world, (theta, phi, RHO0); the pixel noise through the back-projection, SIGMA_RHO2 on rho
inline void meas_initialize(float x, float y, float th, float z0, float z1, landmark *l) {
    float c = cos(th + CAM_YAW), s = sin(th + CAM_YAW);
    float u = (z0 - CU) / FKU, v = (z1 - CV) / FKV;
    // R_wc = Rz(th + yaw) Mnt: the ray r = R_wc (u, v, 1) and the columns R_wc e_x, R_wc e_y
    float3 w = (float3)(MNT00 * u + MNT01 * v + MNT02, MNT10 * u + MNT11 * v + MNT12, MNT20 * u + MNT21 * v + MNT22);
    float3 r = (float3)(c * w.x - s * w.y, s * w.x + c * w.y, w.z);
    float3 cu = (float3)(c * MNT00 - s * MNT10, s * MNT00 + c * MNT10, MNT20) / FKU;
    float3 cv = (float3)(c * MNT01 - s * MNT11, s * MNT01 + c * MNT11, MNT21) / FKV;
    float q = r.x * r.x + r.y * r.y, sq = sqrt(q), n2 = q + r.z * r.z;
    l->mu[0] = atan2(r.y, r.x);
    l->mu[1] = atan2(r.z, sq);
    l->mu[2] = RHO0;
    // G = d(theta, phi) / d r, then Jz = G (cu, cv)
    float3 g0 = (float3)(-r.y / q, r.x / q, 0.0f), g1 = (float3)(-r.x * r.z, -r.y * r.z, q) / (sq * n2);
    float j00 = dot(g0, cu), j01 = dot(g0, cv), j10 = dot(g1, cu), j11 = dot(g1, cv);
    for (int i = 0; i < 9; ++i) l->C[i] = 0.0f;
    l->C[0] = Q0 * (j00 * j00 + j01 * j01);
    l->C[1] = l->C[3] = Q0 * (j00 * j10 + j01 * j11);
    l->C[4] = Q0 * (j10 * j10 + j11 * j11);
    l->C[8] = SIGMA_RHO2;
    float3 p = cam_position(x, y, th);
    l->a[0] = p.x; l->a[1] = p.y; l->a[2] = p.z;
}

#else  // range-bearing point landmarks
inline void meas_jacobians(float x, float y, float th, const landmark *l, float *z, float *Hs, float *Hm) {
    rb_terms(x, y, th, l->mu[0], l->mu[1], &z[0], &z[1], Hm, Hs);
}

inline void meas_innovation(float z0, float z1, const float *z, float *n) {
    n[0] = z0 - z[0]; n[1] = wrap(z1 - z[1]);
}

inline bool meas_sees(float x, float y, float th, const landmark *l) {
    return rb_visible(x, y, th, l->mu[0], l->mu[1]);
}

// the inverse observation at the pose, covariance G Q G^T with G = [[c, -r s], [s, r c]]
inline void meas_initialize(float x, float y, float th, float r, float b, landmark *l) {
    float c0 = cos(th), s0 = sin(th), phi = th + YAW + b;
    float c = cos(phi), s = sin(phi);
    l->mu[0] = x + OX * c0 - OY * s0 + r * c;
    l->mu[1] = y + OX * s0 + OY * c0 + r * s;
    l->C[0] = c * c * Q0 + r * r * s * s * Q1;
    l->C[1] = l->C[2] = c * s * Q0 - r * r * s * c * Q1;
    l->C[3] = s * s * Q0 + r * r * c * c * Q1;
}
#endif
