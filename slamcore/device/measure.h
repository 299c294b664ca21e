// The measurement models (slamcore/models/range_bearing.py and camera.py) behind one interface, chosen at build
// time (CAMERA 0 or 1), for both APIs. A landmark is LD floats of EKF mean, an LD x LD covariance (row-major) and
// LA floats of anchor (the camera's first-view position; none for point landmarks). Slot j of particle m holds
// AT(lm_mean, LD * j + i), AT(lm_cov, LD * LD * j + i) and AT(lm_anchor, LA * j + i).
//
//   meas_jacobians(x, y, th, l)        z_hat, H_s = dh/ds (2x3) and H_m = dh/dmu (2xLD), row-major
//   meas_innovation(z0, z1, z_hat)     z - z_hat, with the bearing wrapped (range-bearing)
//   meas_sees(x, y, th, l)             whether the landmark is expected in view from the pose
//   meas_initialize(x, y, th, z0, z1)  FB4: mean, covariance and anchor of a new landmark

#define LA1 (LA > 0 ? LA : 1)
#define LM_PARAMS GPTR(const float, lm_mean) GPTR(const float, lm_cov) GPTR(const float, lm_anchor)
#define LM_ARGS GARG(lm_mean) GARG(lm_cov) GARG(lm_anchor)

DEFSTRUCT(Landmark) { float mu[LD]; float C[LD * LD]; float a[LA1]; };

// a measurement's prediction and Jacobians
DEFSTRUCT(Jacobians) { V2 z; float Hs[6]; float Hm[2 * LD]; };

FN Landmark load_lm(LM_PARAMS int m, int j) {
    Landmark l;
    for (int i = 0; i < LD; ++i) l.mu[i] = AT(lm_mean, LD * j + i);
    for (int i = 0; i < LD * LD; ++i) l.C[i] = AT(lm_cov, LD * LD * j + i);
    for (int i = 0; i < LA1; ++i) l.a[i] = 0.0f;
    for (int i = 0; i < LA; ++i) l.a[i] = AT(lm_anchor, LA * j + i);
    return l;
}

// slot j's mean and anchor, all that meas_sees reads (the covariance is left zero: a scan over the map's slots
// reads LD * LD floats less a slot)
FN Landmark load_lm_point(LM_PARAMS int m, int j) {
    Landmark l;
    for (int i = 0; i < LD; ++i) l.mu[i] = AT(lm_mean, LD * j + i);
    for (int i = 0; i < LD * LD; ++i) l.C[i] = 0.0f;
    for (int i = 0; i < LA1; ++i) l.a[i] = 0.0f;
    for (int i = 0; i < LA; ++i) l.a[i] = AT(lm_anchor, LA * j + i);
    return l;
}

#ifdef LM_WRITABLE
// the mean and covariance (FB3's update; FB4 writes the anchor too)
FN void store_lm(GPTR(float, lm_mean) GPTR(float, lm_cov) int m, int j, Landmark l) {
    for (int i = 0; i < LD; ++i) AT(lm_mean, LD * j + i) = l.mu[i];
    for (int i = 0; i < LD * LD; ++i) AT(lm_cov, LD * LD * j + i) = l.C[i];
}
#endif

// H C H^T (x, y, z: the symmetric 2x2) of H (2 x LD) and C (LD x LD)
FN V3 quad_lm(float H[2 * LD], float C[LD * LD]) {
    V3 o = MAKE3(0.0f, 0.0f, 0.0f);
    for (int i = 0; i < LD; ++i) {
        float t0 = 0.0f, t1 = 0.0f;
        for (int k = 0; k < LD; ++k) { t0 += H[k] * C[k * LD + i]; t1 += H[LD + k] * C[k * LD + i]; }
        o += MAKE3(t0 * H[i], t0 * H[LD + i], t1 * H[LD + i]);
    }
    return o;
}

#if CAMERA
// R_cw d at heading th (c, s = cos, sin of th + CAM_YAW): R_cw = (Rz Mnt)^T, so R_cw d = Mnt^T (Rz^T d)
FN V3 cam_rot(float c, float s, V3 d) {
    float e0 = c * d.x + s * d.y, e1 = c * d.y - s * d.x, e2 = d.z;
    return MAKE3(MNT00 * e0 + MNT10 * e1 + MNT20 * e2, MNT01 * e0 + MNT11 * e1 + MNT21 * e2,
                 MNT02 * e0 + MNT12 * e1 + MNT22 * e2);
}

FN V3 cam_position(float x, float y, float th) {
    float c = cos(th), s = sin(th);
    return MAKE3(x + CAM_X * c - CAM_Y * s, y + CAM_X * s + CAM_Y * c, CAM_H);
}

// h_c = R_cw (rho (a - c) + m), with d = rho (a - c) + m and a - c for the Jacobians
DEFSTRUCT(CamRay) { V3 hc; V3 d; V3 ac; };

FN CamRay cam_direction(float x, float y, float th, Landmark l) {
    CamRay o;
    float cp = cos(l.mu[1]);
    o.ac = MAKE3(l.a[0], l.a[1], l.a[2]) - cam_position(x, y, th);
    o.d = l.mu[2] * o.ac + MAKE3(cp * cos(l.mu[0]), cp * sin(l.mu[0]), sin(l.mu[1]));
    o.hc = cam_rot(cos(th + CAM_YAW), sin(th + CAM_YAW), o.d);
    return o;
}

FN Jacobians meas_jacobians(float x, float y, float th, Landmark l) {
    Jacobians o;
    CamRay ray = cam_direction(x, y, th, l);
    V3 hc = ray.hc, d = ray.d;
    float c = cos(th + CAM_YAW), s = sin(th + CAM_YAW), c0 = cos(th), s0 = sin(th), rho = l.mu[2];
    float iz = 1.0f / hc.z;
    o.z = MAKE2(CU + FKU * hc.x * iz, CV + FKV * hc.y * iz);
    // rows of d pixel / d h_c
    V3 p0 = MAKE3(FKU * iz, 0.0f, -FKU * hc.x * iz * iz), p1 = MAKE3(0.0f, FKV * iz, -FKV * hc.y * iz * iz);
    // d h_c / d s: x and y move the camera; theta moves it and turns R_cw (d R_cw / d th = -R_cw [e_z]x)
    V3 dc = MAKE3(-CAM_X * s0 - CAM_Y * c0, CAM_X * c0 - CAM_Y * s0, 0.0f);
    V3 D0 = cam_rot(c, s, MAKE3(-rho, 0.0f, 0.0f)), D1 = cam_rot(c, s, MAKE3(0.0f, -rho, 0.0f));
    V3 D2 = cam_rot(c, s, MAKE3(d.y, -d.x, 0.0f) - rho * dc);
    o.Hs[0] = dot(p0, D0); o.Hs[1] = dot(p0, D1); o.Hs[2] = dot(p0, D2);
    o.Hs[3] = dot(p1, D0); o.Hs[4] = dot(p1, D1); o.Hs[5] = dot(p1, D2);
    // d h_c / d mu: the ray turns with (theta_i, phi_i); rho scales (a - c)
    float ct = cos(l.mu[0]), st = sin(l.mu[0]), cp = cos(l.mu[1]), sp = sin(l.mu[1]);
    V3 M0 = cam_rot(c, s, MAKE3(-cp * st, cp * ct, 0.0f)), M1 = cam_rot(c, s, MAKE3(-sp * ct, -sp * st, cp));
    V3 M2 = cam_rot(c, s, ray.ac);
    o.Hm[0] = dot(p0, M0); o.Hm[1] = dot(p0, M1); o.Hm[2] = dot(p0, M2);
    o.Hm[3] = dot(p1, M0); o.Hm[4] = dot(p1, M1); o.Hm[5] = dot(p1, M2);
    return o;
}

FN V2 meas_innovation(float z0, float z1, V2 zh) { return MAKE2(z0 - zh.x, z1 - zh.y); }

FN bool meas_sees(float x, float y, float th, Landmark l) {
    V3 hc = cam_direction(x, y, th, l).hc;
    if (!(hc.z > 0.0f)) return false;
    float u = CU + FKU * hc.x / hc.z, v = CV + FKV * hc.y / hc.z;
    return u >= 0.0f && u < WIDTH_PX && v >= 0.0f && v < HEIGHT_PX && hc.z > MIN_DEPTH * l.mu[2];
}

// the pixel's ray in the world, (theta, phi, RHO0); the pixel noise through the back-projection, SIGMA_RHO2 on rho
FN Landmark meas_initialize(float x, float y, float th, float z0, float z1) {
    Landmark l;
    float c = cos(th + CAM_YAW), s = sin(th + CAM_YAW);
    float u = (z0 - CU) / FKU, v = (z1 - CV) / FKV;
    // R_wc = Rz(th + yaw) Mnt: the ray r = R_wc (u, v, 1) and the columns R_wc e_x, R_wc e_y
    V3 w = MAKE3(MNT00 * u + MNT01 * v + MNT02, MNT10 * u + MNT11 * v + MNT12, MNT20 * u + MNT21 * v + MNT22);
    V3 r = MAKE3(c * w.x - s * w.y, s * w.x + c * w.y, w.z);
    V3 cu = MAKE3(c * MNT00 - s * MNT10, s * MNT00 + c * MNT10, MNT20) / FKU;
    V3 cv = MAKE3(c * MNT01 - s * MNT11, s * MNT01 + c * MNT11, MNT21) / FKV;
    float q = r.x * r.x + r.y * r.y, sq = sqrt(q), n2 = q + r.z * r.z;
    l.mu[0] = ATAN2(r.y, r.x);
    l.mu[1] = ATAN2(r.z, sq);
    l.mu[2] = RHO0;
    // G = d(theta, phi) / d r, then Jz = G (cu, cv)
    V3 g0 = MAKE3(-r.y / q, r.x / q, 0.0f), g1 = MAKE3(-r.x * r.z, -r.y * r.z, q) / (sq * n2);
    float j00 = dot(g0, cu), j01 = dot(g0, cv), j10 = dot(g1, cu), j11 = dot(g1, cv);
    for (int i = 0; i < 9; ++i) l.C[i] = 0.0f;
    l.C[0] = Q0 * (j00 * j00 + j01 * j01);
    l.C[1] = Q0 * (j00 * j10 + j01 * j11);
    l.C[3] = l.C[1];
    l.C[4] = Q0 * (j10 * j10 + j11 * j11);
    l.C[8] = SIGMA_RHO2;
    V3 p = cam_position(x, y, th);
    l.a[0] = p.x; l.a[1] = p.y; l.a[2] = p.z;
    return l;
}

#else  // range-bearing point landmarks
// the prediction of landmark (lx, ly) from pose (x, y, th) with the sensor at offset (OX, OY, YAW)
// (slamcore.models.range_bearing.RangeBearing.terms)
FN Jacobians meas_jacobians(float x, float y, float th, Landmark l) {
    Jacobians o;
    float c = cos(th), s = sin(th);
    float dpx = -OX * s - OY * c, dpy = OX * c - OY * s;
    float dx = l.mu[0] - (x + OX * c - OY * s), dy = l.mu[1] - (y + OX * s + OY * c);
    float q = max(dx * dx + dy * dy, 1e-18f), r = sqrt(q);
    o.Hm[0] = dx / r; o.Hm[1] = dy / r; o.Hm[2] = -dy / q; o.Hm[3] = dx / q;
    o.z = MAKE2(r, wrap(ATAN2(dy, dx) - th - YAW));
    o.Hs[0] = -o.Hm[0]; o.Hs[1] = -o.Hm[1]; o.Hs[2] = -(o.Hm[0] * dpx + o.Hm[1] * dpy);
    o.Hs[3] = -o.Hm[2]; o.Hs[4] = -o.Hm[3]; o.Hs[5] = -(o.Hm[2] * dpx + o.Hm[3] * dpy) - 1.0f;
    return o;
}

FN V2 meas_innovation(float z0, float z1, V2 zh) { return MAKE2(z0 - zh.x, wrap(z1 - zh.y)); }

// whether the landmark lies in the sensor's range and field of view from pose (x, y, th)
FN bool meas_sees(float x, float y, float th, Landmark l) {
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
FN Landmark meas_initialize(float x, float y, float th, float r, float b) {
    Landmark l;
    float c0 = cos(th), s0 = sin(th), phi = th + YAW + b;
    float c = cos(phi), s = sin(phi);
    l.mu[0] = x + OX * c0 - OY * s0 + r * c;
    l.mu[1] = y + OX * s0 + OY * c0 + r * s;
    l.C[0] = c * c * Q0 + r * r * s * s * Q1;
    l.C[1] = c * s * Q0 - r * r * s * c * Q1;
    l.C[2] = l.C[1];
    l.C[3] = s * s * Q0 + r * r * c * c * Q1;
    l.a[0] = 0.0f;
    return l;
}
#endif

#define PREDICTED_PARAMS GPTR(const float, pose_pred) GPTR(const float, pose_cov) LM_PARAMS
#define PREDICTED_ARGS GARG(pose_pred) GARG(pose_cov) LM_ARGS
