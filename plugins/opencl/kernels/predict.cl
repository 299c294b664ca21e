// FB1 prediction (slamcore.blocks.predict; the reference is slamcore/reference/predict.py): one work-item per
// particle; the body is slamcore/device/motion.h.
//
// Per reading r (host-computed, particle-independent): u[3r..] the reading, sd[2r..] its noise std,
// d0[2r..] = (delta_s, delta_theta) noise-free, jac[4r..] = d(delta_s, delta_theta) / d(u1, u2) row-major.

#define U(i) u[i]
#define SD(i) sd[i]
#define D0(i) d0[i]
#define JAC(i) jac[i]
#define READINGS_PARAMS __global const float *u, __global const float *sd, __global const float *d0, \
                        __global const float *jac,
#include "device:motion.h"

// one particle's fb1_predict, called by its own kernel and by fused_step (kernels/step.cl)
inline void fb1_one(__global float *pose, __global float *pose_pred, __global float *pose_cov,
                    __global const float *u, __global const float *sd, __global const float *d0,
                    __global const float *jac, const int n, const uint step, const uint k0, const uint k1, const int m) {
    Predicted p = predict_particle(u, sd, d0, jac, m, (float3)(AT(pose, 0), AT(pose, 1), AT(pose, 2)), n, step, k0,
                                   k1);
    AT(pose, 0) = p.drawn.x; AT(pose, 1) = p.drawn.y; AT(pose, 2) = p.drawn.z;
    AT(pose_pred, 0) = p.mean.x; AT(pose_pred, 1) = p.mean.y; AT(pose_pred, 2) = p.mean.z;
    for (int i = 0; i < 9; ++i) AT(pose_cov, i) = p.R[i];
}

__kernel void fb1_predict(__global float *pose, __global float *pose_pred, __global float *pose_cov,
                          __global const float *u, __global const float *sd, __global const float *d0,
                          __global const float *jac, const int n, const uint step, const uint k0, const uint k1) {
    const int m = get_global_id(0);
    if (m >= M) return;
    fb1_one(pose, pose_pred, pose_cov, u, sd, d0, jac, n, step, k0, k1, m);
}
