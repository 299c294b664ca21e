// FB1 prediction (slamcore.blocks.predict; the reference is slamcore/reference/predict.py): one work-item per
// particle. Every control reading is perturbed with the motion noise (paper eq. 4-5; reading r takes normals
// (0, 1) or (2, 3) of counter draw r / 2) and composed into the sample; the noise-free mean from the same start and
// its covariance R = sum_s J_s V_s M_s V_s^T J_s^T follow from the host's per-reading terms.
//
// Per reading r (host-computed, particle-independent): u[3r..] the reading, sd[2r..] its noise std,
// d0[2r..] = (delta_s, delta_theta) noise-free, jac[4r..] = d(delta_s, delta_theta) / d(u1, u2) row-major.

inline void displacement(float u0, float u1, float dt, float *ds, float *dth) {
    u0 *= SCALE0; u1 *= SCALE1;
#if MOTION == 1  // diff_drive: wheel displacements
    *ds = 0.5f * (u0 + u1); *dth = (u1 - u0) / TRACK_WIDTH;
#elif MOTION == 2  // unicycle: v, w rates
    *ds = u0 * dt; *dth = u1 * dt;
#else  // ackermann: encoder speed, steering
    float t = tan(u1);
    float vc = u0 / (1.0f - t * ENC_OFFSET / WHEELBASE);
    *ds = vc * dt; *dth = vc * dt * t / WHEELBASE;
#endif
}

__kernel void fb1_predict(__global float *pose, __global float *pose_pred, __global float *pose_cov,
                          __global const float *u, __global const float *sd, __global const float *d0,
                          __global const float *jac, const int n, const uint step, const uint k0, const uint k1) {
    const int m = get_global_id(0);
    if (m >= M) return;
    const float x0 = AT(pose, 0), y0 = AT(pose, 1), t0 = AT(pose, 2);
    if (n == 0) {
        AT(pose_pred, 0) = x0; AT(pose_pred, 1) = y0; AT(pose_pred, 2) = t0;
        for (int i = 0; i < 9; ++i) AT(pose_cov, i) = 0.0f;
        return;
    }
    // the sample
    float x = x0, y = y0, th = t0, acc = 0.0f;
    float4 z = (float4)(0.0f);
    for (int r = 0; r < n; ++r) {
        if ((r & 1) == 0) z = normals((uint)m, (uint)(r >> 1), 1u, step, k0, k1);
        float e0 = (r & 1) ? z.z : z.x, e1 = (r & 1) ? z.w : z.y;
        float ds, dth;
        displacement(u[3 * r] + sd[2 * r] * e0, u[3 * r + 1] + sd[2 * r + 1] * e1, u[3 * r + 2], &ds, &dth);
        float a = t0 + acc + 0.5f * dth;
        x += ds * cos(a); y += ds * sin(a);
        acc += dth;
    }
    AT(pose, 0) = x; AT(pose, 1) = y; AT(pose, 2) = wrap(t0 + acc);
    // the noise-free mean and the sums of its steps
    float sx = 0.0f, sy = 0.0f;
    acc = 0.0f;
    for (int r = 0; r < n; ++r) {
        float a = t0 + acc + 0.5f * d0[2 * r + 1];
        sx += d0[2 * r] * cos(a); sy += d0[2 * r] * sin(a);
        acc += d0[2 * r + 1];
    }
    AT(pose_pred, 0) = x0 + sx; AT(pose_pred, 1) = y0 + sy; AT(pose_pred, 2) = wrap(t0 + acc);
    // R: J_s adds the shears (A_s, B_s) of the readings after s
    float R00 = 0, R01 = 0, R02 = 0, R11 = 0, R12 = 0, R22 = 0, px = 0.0f, py = 0.0f;
    acc = 0.0f;
    for (int r = 0; r < n; ++r) {
        float ds = d0[2 * r], dth = d0[2 * r + 1];
        float a = t0 + acc + 0.5f * dth, c = cos(a), s = sin(a);
        acc += dth;
        px += ds * c; py += ds * s;
        float A = -(sy - py), B = sx - px, h = 0.5f * ds;
        float j00 = jac[4 * r], j01 = jac[4 * r + 1], j10 = jac[4 * r + 2], j11 = jac[4 * r + 3];
        float w00 = c * j00 - h * s * j10 + A * j10, w01 = c * j01 - h * s * j11 + A * j11;
        float w10 = s * j00 + h * c * j10 + B * j10, w11 = s * j01 + h * c * j11 + B * j11;
        float v0 = sd[2 * r] * sd[2 * r], v1 = sd[2 * r + 1] * sd[2 * r + 1];
        R00 += w00 * w00 * v0 + w01 * w01 * v1;
        R11 += w10 * w10 * v0 + w11 * w11 * v1;
        R22 += j10 * j10 * v0 + j11 * j11 * v1;
        R01 += w00 * w10 * v0 + w01 * w11 * v1;
        R02 += w00 * j10 * v0 + w01 * j11 * v1;
        R12 += w10 * j10 * v0 + w11 * j11 * v1;
    }
    AT(pose_cov, 0) = R00; AT(pose_cov, 1) = R01; AT(pose_cov, 2) = R02;
    AT(pose_cov, 3) = R01; AT(pose_cov, 4) = R11; AT(pose_cov, 5) = R12;
    AT(pose_cov, 6) = R02; AT(pose_cov, 7) = R12; AT(pose_cov, 8) = R22;
}
