// FB3 estimation (slamcore/reference/estimate.py; as plugins/opencl/kernels/estimate.cl): one invocation per
// particle: weights at the predicted pose, Joseph-form landmark updates at the sampled pose, the new-landmark
// penalty under maximum likelihood, existence counting. counters[0] += slots freed.

layout(std430, binding = 0) readonly buffer Pose { float pose[]; };
layout(std430, binding = 1) readonly buffer PosePred { float pose_pred[]; };
layout(std430, binding = 2) readonly buffer PoseCov { float pose_cov[]; };
layout(std430, binding = 3) buffer LmMean { float lm_mean[]; };
layout(std430, binding = 4) buffer LmCov { float lm_cov[]; };
layout(std430, binding = 5) readonly buffer LmAnchor { float lm_anchor[]; };
layout(std430, binding = 6) buffer LmId { int lm_id[]; };
layout(std430, binding = 7) buffer LmExist { int lm_exist[]; };
layout(std430, binding = 8) buffer LmCount { int lm_count[]; };
layout(std430, binding = 9) readonly buffer Assoc { int assoc[]; };
layout(std430, binding = 10) buffer LogWeight { float log_weight[]; };
layout(std430, binding = 11) readonly buffer Z { float z[]; };
layout(std430, binding = 12) buffer Counters { int counters[]; };
uniform int K;
uniform int k_begin;  // this dispatch's observations [k_begin, k_end) (the host splits large steps, as for
uniform int k_end;    // association); the dispatch with k_end == K also counts existence

#define LM_WRITABLE
#include "predicted.glsl"

// the landmark's EKF update at the sampled pose, in Joseph form (as ekf_update in estimate.cl):
// S = H_m C H_m^T + Q, G = C H_m^T S^-1, mu += G nu, C = (I - G H_m) C (I - G H_m)^T + G Q G^T
Landmark ekf_update(float x, float y, float th, Landmark l, float z0, float z1) {
    vec2 zh;
    float Hs[6], Hm[2 * LD], T[2 * LD], G[2 * LD], A[LD * LD], AC[LD * LD];
    meas_jacobians(x, y, th, l, zh, Hs, Hm);
    vec2 n = meas_innovation(z0, z1, zh);
    for (int i = 0; i < LD; ++i) {
        T[2 * i] = 0.0; T[2 * i + 1] = 0.0;
        for (int k = 0; k < LD; ++k) {
            T[2 * i] += l.C[i * LD + k] * Hm[k];
            T[2 * i + 1] += l.C[i * LD + k] * Hm[LD + k];
        }
    }
    float s0 = Q0, s1 = 0.0, s2 = Q1, i00, i01, i11;
    for (int i = 0; i < LD; ++i) {
        s0 += Hm[i] * T[2 * i]; s1 += Hm[i] * T[2 * i + 1]; s2 += Hm[LD + i] * T[2 * i + 1];
    }
    inv_sym2(s0, s1, s2, i00, i01, i11);
    for (int i = 0; i < LD; ++i) {
        G[2 * i] = T[2 * i] * i00 + T[2 * i + 1] * i01;
        G[2 * i + 1] = T[2 * i] * i01 + T[2 * i + 1] * i11;
    }
    for (int i = 0; i < LD; ++i)
        for (int k = 0; k < LD; ++k)
            A[i * LD + k] = (i == k ? 1.0 : 0.0) - G[2 * i] * Hm[k] - G[2 * i + 1] * Hm[LD + k];
    for (int i = 0; i < LD; ++i)
        for (int k = 0; k < LD; ++k) {
            AC[i * LD + k] = 0.0;
            for (int q = 0; q < LD; ++q) AC[i * LD + k] += A[i * LD + q] * l.C[q * LD + k];
        }
    for (int i = 0; i < LD; ++i) {
        l.mu[i] += G[2 * i] * n.x + G[2 * i + 1] * n.y;
        for (int k = i; k < LD; ++k) {
            float v = G[2 * i] * G[2 * k] * Q0 + G[2 * i + 1] * G[2 * k + 1] * Q1;
            for (int q = 0; q < LD; ++q) v += AC[i * LD + q] * A[k * LD + q];
            l.C[i * LD + k] = v;
            l.C[k * LD + i] = v;
        }
    }
    return l;
}

#define HIT (1 << 30)
#define SEEN (1 << 29)

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    float x = AT(pose, 0), y = AT(pose, 1), th = AT(pose, 2);
    float lw = 0.0;
    int fresh = 0;
    for (int k = k_begin; k < k_end; ++k) {
        int a = AT(assoc, k);
        if (a == NEW) { fresh += 1; continue; }
        if (a == IGNORED) continue;
        bool gated = a <= GATED;
        int j = gated ? GATED - a : a;
        vec2 zh;
        vec3 S = predicted(m, j, zh);
        if (gated) {
            float i00, i01, i11;
            float det = inv_sym2(S.x, S.y, S.z, i00, i01, i11);
            lw += -0.5 * GATE_CHI2 - 0.5 * (LOG_2PI_SQ + log(det));
            continue;
        }
        vec2 n = meas_innovation(z[2 * k], z[2 * k + 1], zh);
        lw += loglik2(n.x, n.y, S.x, S.y, S.z);
        store_lm(m, j, ekf_update(x, y, th, load_lm(m, j), z[2 * k], z[2 * k + 1]));
    }
#if ASSOC_ML
    lw += float(fresh) * LOG_P0;
#endif
    AT(log_weight, 0) += lw;
    if (k_end < K) return;
    // existence in O(K + L): the hit and the gated slots are marked in their counters first (HIT, SEEN added;
    // counters stay below SEEN), then every occupied slot is settled once
    for (int k = 0; k < K; ++k) {
        int a = AT(assoc, k);
        if (a >= 0) AT(lm_exist, a) += HIT + 1;
        else if (a <= GATED) AT(lm_exist, GATED - a) += SEEN;
    }
    int removed = 0, occupied = 0;
    for (int j = 0; j < L; ++j) {
        if (AT(lm_id, j) == FREE) continue;
        int e = AT(lm_exist, j);
        if (e >= HIT) e -= HIT;
        else if (e >= SEEN) e -= SEEN;
        else if (meas_sees(x, y, th, load_lm(m, j))) e -= EXIST_MISS;
        if (e < 0) { AT(lm_id, j) = FREE; e = 0; removed += 1; }
        else occupied += 1;
        AT(lm_exist, j) = e;
    }
    if (removed > 0) {
        AT(lm_count, 0) = occupied;
        atomicAdd(counters[0], removed);
    }
}
