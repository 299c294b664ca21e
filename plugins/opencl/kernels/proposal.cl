// FB2 proposal (slamcore.blocks.proposal; reference slamcore/reference/proposal.py): one work-item per particle;
// the body is slamcore/device/proposal.h. A particle with no match keeps FB1's sample; one with matches adds their
// sequential log-likelihood to its log weight (zero unless filter.weights is joint).

#include "device:proposal.h"

// one particle's fb2_proposal, called by its own kernel and by fused_step (kernels/step.cl)
inline void fb2_one(__global float *pose, __global const float *pose_pred, __global const float *pose_cov,
                    __global const float *lm_mean, __global const float *lm_cov,
                    __global const float *lm_anchor, __global const int *assoc,
                    __global const float *z, __global float *log_weight, const int K, const uint step,
                    const uint k0, const uint k1, const int m) {
    Proposed p = propose_particle(pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, assoc, z, m, K, step, k0, k1);
    if (!p.matched) return;
    AT(log_weight, 0) += p.log_lik;
    AT(pose, 0) = p.drawn.x; AT(pose, 1) = p.drawn.y; AT(pose, 2) = p.drawn.z;
}

__kernel void fb2_proposal(__global float *pose, __global const float *pose_pred, __global const float *pose_cov,
                           __global const float *lm_mean, __global const float *lm_cov,
                           __global const float *lm_anchor, __global const int *assoc,
                           __global const float *z, __global float *log_weight, const int K, const uint step,
                           const uint k0, const uint k1) {
    const int m = get_global_id(0);
    if (m >= M) return;
    fb2_one(pose, pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, assoc, z, log_weight, K, step, k0, k1, m);
}
