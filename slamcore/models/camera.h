// The camera's branch of slamcore/device/measure.h (slamcore.models.camera.Camera.device_source): pinhole
// projection of inverse-depth landmarks, with the constants of Camera.device_constants.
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

