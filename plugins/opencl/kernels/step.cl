// FB1, association, FB2, FB3 and FB4 of one particle in one work-item. The five blocks read and write only their
// own particle's fields (FB5 alone crosses particles), so one launch runs them in turn, through the per-particle
// functions their own kernels call (not by calling those kernels: Intel's CPU runtime miscompiled a kernel called
// from a kernel, giving other results from run to run). A pipelined step (backends.sync: step) launches it when
// every one of those blocks runs on this backend with nothing between them; with K = 0 association, FB2 and FB4
// do nothing, as their own launches would.

__kernel void fused_step(__global float *pose, __global float *pose_pred, __global float *pose_cov,
                         __global const float *u, __global const float *sd, __global const float *d0,
                         __global const float *jac, const int n, const uint step, const uint k0, const uint k1,
                         __global float *lm_mean, __global float *lm_cov, __global float *lm_anchor,
                         __global long *lm_id, __global float *lm_desc, __global int *lm_exist,
                         __global int *lm_count, __global int *assoc, __global float *log_weight,
                         __global const float *z, __global const long *ids, __global const float *desc, const int K,
                         const long id_base, __global int *counters) {
    const int m = get_global_id(0);
    if (m >= M) return;
    fb1_one(pose, pose_pred, pose_cov, u, sd, d0, jac, n, step, k0, k1, m);
    associate_one(pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, lm_id, lm_desc, assoc, z, ids, desc, K, m);
    fb2_one(pose, pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, assoc, z, log_weight, K, step, k0, k1, m);
    fb3_one(pose, pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, lm_id, lm_exist, lm_count, assoc, log_weight, z,
            K, counters, m);
    fb4_one(pose, lm_mean, lm_cov, lm_anchor, lm_id, lm_exist, lm_count, lm_desc, assoc, z, ids, desc, K, id_base,
            counters, m);
}
