// FB3 estimation (slamcore.blocks.estimate; reference slamcore/reference/estimate.py): one work-item per
// particle; the body is slamcore/device/estimate.h. counters[0] += slots freed.

#include "device:estimate.h"

// one particle's fb3_estimate, called by its own kernel and by fused_step (kernels/step.cl)
inline void fb3_one(__global const float *pose, __global const float *pose_pred,
                    __global const float *pose_cov, __global float *lm_mean, __global float *lm_cov,
                    __global const float *lm_anchor, __global long *lm_id, __global int *lm_exist,
                    __global int *lm_count, __global const int *assoc, __global float *log_weight,
                    __global const float *z, const int K, __global int *counters, const int m) {
    estimate_particle(pose, pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, lm_id, lm_exist, lm_count, assoc,
                      log_weight, z, counters, m, K, 0, K);
}

__kernel void fb3_estimate(__global const float *pose, __global const float *pose_pred,
                           __global const float *pose_cov, __global float *lm_mean, __global float *lm_cov,
                           __global const float *lm_anchor, __global long *lm_id, __global int *lm_exist,
                           __global int *lm_count, __global const int *assoc, __global float *log_weight,
                           __global const float *z, const int K, __global int *counters) {
    const int m = get_global_id(0);
    if (m >= M) return;
    fb3_one(pose, pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, lm_id, lm_exist, lm_count, assoc, log_weight, z, K, counters, m);
}
