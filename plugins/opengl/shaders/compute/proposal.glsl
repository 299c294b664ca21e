// FB2 proposal in compute mode: one invocation per particle (the body is slamcore/device/proposal.h); a particle
// with matches adds their sequential log-likelihood to its log weight (zero unless filter.weights is joint).

layout(std430, binding = 0) buffer Pose { float pose[]; };
layout(std430, binding = 1) readonly buffer PosePred { float pose_pred[]; };
layout(std430, binding = 2) readonly buffer PoseCov { float pose_cov[]; };
layout(std430, binding = 3) readonly buffer LmMean { float lm_mean[]; };
layout(std430, binding = 4) readonly buffer LmCov { float lm_cov[]; };
layout(std430, binding = 5) readonly buffer LmAnchor { float lm_anchor[]; };
layout(std430, binding = 6) readonly buffer Assoc { int assoc[]; };
layout(std430, binding = 7) readonly buffer Z { float z[]; };
layout(std430, binding = 8) buffer LogWeight { float log_weight[]; };
uniform int K;
uniform uint step;
uniform uint k0;
uniform uint k1;

#include "device:measure.h"
#include "device:proposal.h"

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    Proposed p = propose_particle(m, K, step, k0, k1);
    if (!p.matched) return;
    AT(log_weight, 0) += p.log_lik;
    AT(pose, 0) = p.drawn.x; AT(pose, 1) = p.drawn.y; AT(pose, 2) = p.drawn.z;
}
