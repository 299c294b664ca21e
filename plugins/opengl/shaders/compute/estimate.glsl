// FB3 estimation in compute mode: one invocation per particle: weights at the predicted pose, Joseph-form
// landmark updates at the sampled pose, the new-landmark penalty under maximum likelihood, existence counting
// (the body is slamcore/device/estimate.h). counters[0] += slots freed.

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
#include "device:measure.h"
#include "device:estimate.h"

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    estimate_particle(m, K, k_begin, k_end);
}
