// FB1 prediction in compute mode: one invocation per particle (the body is ../predict.glsl); the readings in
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
#include "predict.glsl"

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    vec3 s, pred;
    float C[9];
    predict_particle(m, vec3(AT(pose, 0), AT(pose, 1), AT(pose, 2)), n, step, k0, k1, s, pred, C);
    AT(pose, 0) = s.x; AT(pose, 1) = s.y; AT(pose, 2) = s.z;
    AT(pose_pred, 0) = pred.x; AT(pose_pred, 1) = pred.y; AT(pose_pred, 2) = pred.z;
    for (int i = 0; i < 9; ++i) AT(pose_cov, i) = C[i];
}
