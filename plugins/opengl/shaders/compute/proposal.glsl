// FB2 proposal in compute mode: one invocation per particle (the body is ../proposal.glsl).

layout(std430, binding = 0) buffer Pose { float pose[]; };
layout(std430, binding = 1) readonly buffer PosePred { float pose_pred[]; };
layout(std430, binding = 2) readonly buffer PoseCov { float pose_cov[]; };
layout(std430, binding = 3) readonly buffer LmMean { float lm_mean[]; };
layout(std430, binding = 4) readonly buffer LmCov { float lm_cov[]; };
layout(std430, binding = 5) readonly buffer LmAnchor { float lm_anchor[]; };
layout(std430, binding = 6) readonly buffer Assoc { int assoc[]; };
layout(std430, binding = 7) readonly buffer Z { float z[]; };
uniform int K;
uniform uint step;
uniform uint k0;
uniform uint k1;

#include "proposal.glsl"

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    vec3 s;
    if (!propose_particle(m, K, step, k0, k1, s)) return;
    AT(pose, 0) = s.x; AT(pose, 1) = s.y; AT(pose, 2) = s.z;
}
