// FB1 prediction of one particle (slamcore/reference/predict.py), for both APIs. Every control reading is
// perturbed with the motion noise (paper eq. 4-5; reading r takes normals (0, 1) or (2, 3) of counter draw r / 2)
// and composed into the sample; the noise-free mean from the same start and its covariance
// R = sum_s J_s V_s M_s V_s^T J_s^T follow from the host's per-reading terms.
//
// The including kernel defines the reading terms' accessors: U(3r..) the reading, SD(2r..) its noise std,
// D0(2r..) = (delta_s, delta_theta) noise-free, JAC(4r..) = d(delta_s, delta_theta) / d(u1, u2) row-major, and
// READINGS_PARAMS / READINGS_ARGS, the parameters that carry them (OpenCL: global pointers; GLSL: nothing).
//
// `displacement` calibrates a reading and runs the motion model's branch (slamcore.models.MotionModel.device_source,
// spliced at the include of model:motion): statements that set d.ds and d.dth from u0, u1 and dt.

DEFSTRUCT(Displacement) { float ds; float dth; };

FN Displacement displacement(float u0, float u1, float dt) {
    Displacement d;
    u0 *= SCALE0; u1 *= SCALE1;
#include "model:motion"
    return d;
}

// FB1's result for one particle: the drawn pose, the noise-free prediction, and R row-major (3 x 3)
DEFSTRUCT(Predicted) { V3 drawn; V3 mean; float R[9]; };

FN Predicted predict_particle(READINGS_PARAMS int m, V3 p0, int n, uint step, uint k0, uint k1) {
    Predicted o;
    float x0 = p0.x, y0 = p0.y, t0 = p0.z;
    if (n == 0) {
        o.drawn = p0; o.mean = p0;
        for (int i = 0; i < 9; ++i) o.R[i] = 0.0f;
        return o;
    }
    float x = x0, y = y0, acc = 0.0f;
    V4 z = MAKE4(0.0f, 0.0f, 0.0f, 0.0f);
    for (int r = 0; r < n; ++r) {
        if ((r & 1) == 0) z = normals(U32(m), U32(r >> 1), 1u, step, k0, k1);
        float e0 = (r & 1) == 1 ? z.z : z.x, e1 = (r & 1) == 1 ? z.w : z.y;
        Displacement d = displacement(U(3 * r) + SD(2 * r) * e0, U(3 * r + 1) + SD(2 * r + 1) * e1, U(3 * r + 2));
        float a = t0 + acc + 0.5f * d.dth;
        x += d.ds * cos(a); y += d.ds * sin(a);
        acc += d.dth;
    }
    o.drawn = MAKE3(x, y, wrap(t0 + acc));
    float sx = 0.0f, sy = 0.0f;
    acc = 0.0f;
    for (int r = 0; r < n; ++r) {
        float a = t0 + acc + 0.5f * D0(2 * r + 1);
        sx += D0(2 * r) * cos(a); sy += D0(2 * r) * sin(a);
        acc += D0(2 * r + 1);
    }
    o.mean = MAKE3(x0 + sx, y0 + sy, wrap(t0 + acc));
    // R: J_s adds the shears (A_s, B_s) of the readings after s
    float R00 = 0.0f, R01 = 0.0f, R02 = 0.0f, R11 = 0.0f, R12 = 0.0f, R22 = 0.0f, px = 0.0f, py = 0.0f;
    acc = 0.0f;
    for (int r = 0; r < n; ++r) {
        float ds = D0(2 * r), dth = D0(2 * r + 1);
        float a = t0 + acc + 0.5f * dth, c = cos(a), s = sin(a);
        acc += dth;
        px += ds * c; py += ds * s;
        float A = -(sy - py), B = sx - px, h = 0.5f * ds;
        float j00 = JAC(4 * r), j01 = JAC(4 * r + 1), j10 = JAC(4 * r + 2), j11 = JAC(4 * r + 3);
        float w00 = c * j00 - h * s * j10 + A * j10, w01 = c * j01 - h * s * j11 + A * j11;
        float w10 = s * j00 + h * c * j10 + B * j10, w11 = s * j01 + h * c * j11 + B * j11;
        float v0 = SD(2 * r) * SD(2 * r), v1 = SD(2 * r + 1) * SD(2 * r + 1);
        R00 += w00 * w00 * v0 + w01 * w01 * v1;
        R11 += w10 * w10 * v0 + w11 * w11 * v1;
        R22 += j10 * j10 * v0 + j11 * j11 * v1;
        R01 += w00 * w10 * v0 + w01 * w11 * v1;
        R02 += w00 * j10 * v0 + w01 * j11 * v1;
        R12 += w10 * j10 * v0 + w11 * j11 * v1;
    }
    o.R[0] = R00; o.R[1] = R01; o.R[2] = R02;
    o.R[3] = R01; o.R[4] = R11; o.R[5] = R12;
    o.R[6] = R02; o.R[7] = R12; o.R[8] = R22;
    return o;
}
