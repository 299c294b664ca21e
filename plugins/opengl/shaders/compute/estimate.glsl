// FB3 estimation in compute mode: one invocation per particle: weights at the predicted pose, Joseph-form
// landmark updates at the sampled pose, the new-landmark penalty under maximum likelihood, existence counting
// (the math is ../estimate.glsl). counters[0] += slots freed.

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
#include "estimate.glsl"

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
        fresh += a == NEW ? 1 : 0;
        lw += obs_log_weight(m, k, a);
        if (a >= 0) store_lm(m, a, ekf_update(x, y, th, load_lm(m, a), Z(2 * k), Z(2 * k + 1)));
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
        bool hit = e >= HIT, seen = !hit && e >= SEEN;
        e -= hit ? HIT + 1 : seen ? SEEN : 0;
        e = settle_exist(e, hit, seen, !hit && !seen && meas_sees(x, y, th, load_lm(m, j)));
        if (e < 0) { AT(lm_id, j) = FREE; e = 0; removed += 1; }
        else occupied += 1;
        AT(lm_exist, j) = e;
    }
    if (removed > 0) {
        AT(lm_count, 0) = occupied;
        atomicAdd(counters[0], removed);
    }
}
