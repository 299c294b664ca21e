// FB1 prediction in compute mode: one invocation per particle (the body is slamcore/device/motion.h); the readings in
// storage buffers.

layout(std430, binding = 0) buffer Pose { float pose[]; };
layout(std430, binding = 1) buffer PosePred { float pose_pred[]; };
layout(std430, binding = 2) buffer PoseCov { float pose_cov[]; };
layout(std430, binding = 3) readonly buffer U { float u[]; };
layout(std430, binding = 4) readonly buffer Sd { float sd[]; };
layout(std430, binding = 5) readonly buffer D0 { float d0[]; };
layout(std430, binding = 6) readonly buffer Jac { float jac[]; };
uniform int n;
uniform uint step;
uniform uint k0;
uniform uint k1;

#define U(i) u[i]
#define SD(i) sd[i]
#define D0(i) d0[i]
#define JAC(i) jac[i]
#define READINGS_PARAMS
#include "device:motion.h"

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    Predicted p = predict_particle(m, vec3(AT(pose, 0), AT(pose, 1), AT(pose, 2)), n, step, k0, k1);
    AT(pose, 0) = p.drawn.x; AT(pose, 1) = p.drawn.y; AT(pose, 2) = p.drawn.z;
    AT(pose_pred, 0) = p.mean.x; AT(pose_pred, 1) = p.mean.y; AT(pose_pred, 2) = p.mean.z;
    for (int i = 0; i < 9; ++i) AT(pose_cov, i) = p.R[i];
}
