// Data association (slamcore.blocks.associate; reference slamcore/reference/associate.py): one work-item per
// particle; the body is slamcore/device/associate.h.

#include "device:associate.h"

// one particle's associate, called by its own kernel and by fused_step (kernels/step.cl)
inline void associate_one(__global const float *pose_pred, __global const float *pose_cov,
                          __global const float *lm_mean, __global const float *lm_cov,
                          __global const float *lm_anchor, __global const long *lm_id, __global const float *lm_desc,
                          __global int *assoc, __global const float *z,
                          __global const long *ids, __global const float *desc, const int K, const int m) {
    associate_particle(pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, lm_id, lm_desc, assoc, z, ids, desc, m, 0, K);
}

__kernel void associate(__global const float *pose_pred, __global const float *pose_cov,
                        __global const float *lm_mean, __global const float *lm_cov,
                        __global const float *lm_anchor, __global const long *lm_id, __global const float *lm_desc,
                        __global int *assoc, __global const float *z,
                        __global const long *ids, __global const float *desc, const int K) {
    const int m = get_global_id(0);
    if (m >= M) return;
    associate_one(pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, lm_id, lm_desc, assoc, z, ids, desc, K, m);
}
