// FB3 estimation (slamcore/reference/estimate.py; as plugins/opencl/kernels/estimate.cl): one invocation per
// particle: weights at the predicted pose, Joseph-form landmark updates at the sampled pose, the new-landmark
// penalty under maximum likelihood, existence counting. counters[0] += slots freed.

layout(std430, binding = 0) readonly buffer Pose { float pose[]; };
layout(std430, binding = 1) readonly buffer PosePred { float pose_pred[]; };
layout(std430, binding = 2) readonly buffer PoseCov { float pose_cov[]; };
layout(std430, binding = 3) buffer LmMean { float lm_mean[]; };
layout(std430, binding = 4) buffer LmCov { float lm_cov[]; };
layout(std430, binding = 5) buffer LmId { int lm_id[]; };
layout(std430, binding = 6) buffer LmExist { int lm_exist[]; };
layout(std430, binding = 7) buffer LmCount { int lm_count[]; };
layout(std430, binding = 8) readonly buffer Assoc { int assoc[]; };
layout(std430, binding = 9) buffer LogWeight { float log_weight[]; };
layout(std430, binding = 10) readonly buffer Z { float z[]; };
layout(std430, binding = 11) buffer Counters { int counters[]; };
uniform int K;

#include "predicted.glsl"

bool rb_visible(float x, float y, float th, float lx, float ly) {
    float c = cos(th), s = sin(th);
    float dx = lx - (x + OX * c - OY * s), dy = ly - (y + OX * s + OY * c);
    float q = dx * dx + dy * dy;
    bool ok = q <= MAX_RANGE2 && q >= MIN_RANGE2;
#if LIMITED_FOV
    ok = ok && (dx * cos(th + YAW) + dy * sin(th + YAW) >= COS_HALF_FOV * sqrt(q));
#endif
    return ok;
}

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    float lw = 0.0;
    int fresh = 0;
    for (int k = 0; k < K; ++k) {
        int a = AT(assoc, k);
        if (a == NEW) { fresh += 1; continue; }
        if (a == IGNORED) continue;
        bool gated = a <= GATED;
        int j = gated ? GATED - a : a;
        float zr, zb, S0, S1, S2;
        predicted(m, j, zr, zb, S0, S1, S2);
        if (gated) {
            float i00, i01, i11;
            float det = inv_sym2(S0, S1, S2, i00, i01, i11);
            lw += -0.5 * GATE_CHI2 - 0.5 * (LOG_2PI_SQ + log(det));
            continue;
        }
        lw += loglik2(z[2 * k] - zr, wrap(z[2 * k + 1] - zb), S0, S1, S2);
        float lx = AT(lm_mean, 2 * j), ly = AT(lm_mean, 2 * j + 1);
        float p = AT(lm_cov, 4 * j), q = AT(lm_cov, 4 * j + 1), r = AT(lm_cov, 4 * j + 3);
        float Hm[4], Hs[6];
        rb_terms(AT(pose, 0), AT(pose, 1), AT(pose, 2), lx, ly, zr, zb, Hm, Hs);
        float t00 = p * Hm[0] + q * Hm[1], t01 = p * Hm[2] + q * Hm[3];
        float t10 = q * Hm[0] + r * Hm[1], t11 = q * Hm[2] + r * Hm[3];
        float s0, s1, s2, i00, i01, i11;
        quad2(Hm, p, q, r, s0, s1, s2);
        inv_sym2(s0 + Q0, s1, s2 + Q1, i00, i01, i11);
        float g00 = t00 * i00 + t01 * i01, g01 = t00 * i01 + t01 * i11;
        float g10 = t10 * i00 + t11 * i01, g11 = t10 * i01 + t11 * i11;
        float n0 = z[2 * k] - zr, n1 = wrap(z[2 * k + 1] - zb);
        float A[4] = float[4](1.0 - (g00 * Hm[0] + g01 * Hm[2]), -(g00 * Hm[1] + g01 * Hm[3]),
                              -(g10 * Hm[0] + g11 * Hm[2]), 1.0 - (g10 * Hm[1] + g11 * Hm[3]));
        float c00, c01, c11;
        quad2(A, p, q, r, c00, c01, c11);
        AT(lm_mean, 2 * j) = lx + g00 * n0 + g01 * n1;
        AT(lm_mean, 2 * j + 1) = ly + g10 * n0 + g11 * n1;
        float v01 = c01 + g00 * g10 * Q0 + g01 * g11 * Q1;
        AT(lm_cov, 4 * j) = c00 + g00 * g00 * Q0 + g01 * g01 * Q1;
        AT(lm_cov, 4 * j + 1) = v01;
        AT(lm_cov, 4 * j + 2) = v01;
        AT(lm_cov, 4 * j + 3) = c11 + g10 * g10 * Q0 + g11 * g11 * Q1;
    }
#if ASSOC_ML
    lw += float(fresh) * LOG_P0;
#endif
    AT(log_weight, 0) += lw;
    float x = AT(pose, 0), y = AT(pose, 1), th = AT(pose, 2);
    int removed = 0, occupied = 0;
    for (int j = 0; j < L; ++j) {
        if (AT(lm_id, j) == FREE) continue;
        bool hit = false, seen = false;
        for (int k = 0; k < K; ++k) {
            int a = AT(assoc, k);
            hit = hit || a == j;
            seen = seen || (a <= GATED && GATED - a == j);
        }
        int e = AT(lm_exist, j);
        if (hit) e += 1;
        else if (!seen && rb_visible(x, y, th, AT(lm_mean, 2 * j), AT(lm_mean, 2 * j + 1))) e -= EXIST_MISS;
        if (e < 0) { AT(lm_id, j) = FREE; e = 0; removed += 1; }
        else occupied += 1;
        AT(lm_exist, j) = e;
    }
    if (removed > 0) {
        AT(lm_count, 0) = occupied;
        atomicAdd(counters[0], removed);
    }
}
