// FB4 landmark initialization (slamcore.blocks.initialize; reference slamcore/reference/initialize.py): one
// work-item per particle; the body is slamcore/device/initialize.h. counters[1] counts new landmarks beyond the
// free slots, counters[2] the first particle that had one.

#include "device:initialize.h"

// one particle's fb4_initialize, called by its own kernel and by fused_step (kernels/step.cl)
inline void fb4_one(__global const float *pose, __global float *lm_mean, __global float *lm_cov,
                    __global float *lm_anchor, __global long *lm_id, __global int *lm_exist,
                    __global int *lm_count, __global float *lm_desc, __global const int *assoc,
                    __global const float *z, __global const long *ids, __global const float *desc,
                    const int K, const long id_base, __global int *counters, const int m) {
    initialize_particle(pose, lm_mean, lm_cov, lm_anchor, lm_id, lm_exist, lm_count, lm_desc, assoc, z, ids, desc,
                        counters, m, K, id_base);
}

__kernel void fb4_initialize(__global const float *pose, __global float *lm_mean, __global float *lm_cov,
                             __global float *lm_anchor, __global long *lm_id, __global int *lm_exist,
                             __global int *lm_count, __global float *lm_desc, __global const int *assoc,
                             __global const float *z, __global const long *ids, __global const float *desc,
                             const int K, const long id_base, __global int *counters) {
    const int m = get_global_id(0);
    if (m >= M) return;
    fb4_one(pose, lm_mean, lm_cov, lm_anchor, lm_id, lm_exist, lm_count, lm_desc, assoc, z, ids, desc, K, id_base, counters, m);
}
