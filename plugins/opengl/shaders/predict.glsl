// FB1 prediction (slamcore/reference/predict.py; the same computation as plugins/opencl/kernels/predict.cl):
// one invocation per particle. Per reading r the host gives u[3r..], sd[2r..] (noise std), d0[2r..] (noise-free
// displacement) and jac[4r..] (its Jacobian in the readings, row-major).

layout(std430, binding = 0) buffer Pose { float pose[]; };
layout(std430, binding = 1) buffer PosePred { float pose_pred[]; };
layout(std430, binding = 2) buffer PoseCov { float pose_cov[]; };
layout(std430, binding = 3) readonly buffer U { float u[]; };
layout(std430, binding = 4) readonly buffer Sd { float sd[]; };
layout(std430, binding = 5) readonly buffer D0 { float d0[]; };
layout(std430, binding = 6) readonly buffer Jac { float jac[]; };
uniform int n;
uniform uint step;
uniform uint k0;
uniform uint k1;

void displacement(float u0, float u1, float dt, out float ds, out float dth) {
    u0 *= SCALE0; u1 *= SCALE1;
#if MOTION == 1
    ds = 0.5 * (u0 + u1); dth = (u1 - u0) / TRACK_WIDTH;
#elif MOTION == 2
    ds = u0 * dt; dth = u1 * dt;
#else
    float t = tan(u1);
    float vc = u0 / (1.0 - t * ENC_OFFSET / WHEELBASE);
    ds = vc * dt; dth = vc * dt * t / WHEELBASE;
#endif
}

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    float x0 = AT(pose, 0), y0 = AT(pose, 1), t0 = AT(pose, 2);
    if (n == 0) {
        AT(pose_pred, 0) = x0; AT(pose_pred, 1) = y0; AT(pose_pred, 2) = t0;
        for (int i = 0; i < 9; ++i) AT(pose_cov, i) = 0.0;
        return;
    }
    float x = x0, y = y0, acc = 0.0;
    vec4 z = vec4(0.0);
    for (int r = 0; r < n; ++r) {
        if ((r & 1) == 0) z = normals(uint(m), uint(r >> 1), 1u, step, k0, k1);
        float e0 = (r & 1) == 1 ? z.z : z.x, e1 = (r & 1) == 1 ? z.w : z.y;
        float ds, dth;
        displacement(u[3 * r] + sd[2 * r] * e0, u[3 * r + 1] + sd[2 * r + 1] * e1, u[3 * r + 2], ds, dth);
        float a = t0 + acc + 0.5 * dth;
        x += ds * cos(a); y += ds * sin(a);
        acc += dth;
    }
    AT(pose, 0) = x; AT(pose, 1) = y; AT(pose, 2) = wrap(t0 + acc);
    float sx = 0.0, sy = 0.0;
    acc = 0.0;
    for (int r = 0; r < n; ++r) {
        float a = t0 + acc + 0.5 * d0[2 * r + 1];
        sx += d0[2 * r] * cos(a); sy += d0[2 * r] * sin(a);
        acc += d0[2 * r + 1];
    }
    AT(pose_pred, 0) = x0 + sx; AT(pose_pred, 1) = y0 + sy; AT(pose_pred, 2) = wrap(t0 + acc);
    float R00 = 0.0, R01 = 0.0, R02 = 0.0, R11 = 0.0, R12 = 0.0, R22 = 0.0, px = 0.0, py = 0.0;
    acc = 0.0;
    for (int r = 0; r < n; ++r) {
        float ds = d0[2 * r], dth = d0[2 * r + 1];
        float a = t0 + acc + 0.5 * dth, c = cos(a), s = sin(a);
        acc += dth;
        px += ds * c; py += ds * s;
        float A = -(sy - py), B = sx - px, h = 0.5 * ds;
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
