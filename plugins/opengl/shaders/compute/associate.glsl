// Data association in compute mode: one invocation per particle, observations [k_begin, k_end) (the body is
// slamcore/device/associate.h).

layout(std430, binding = 0) readonly buffer PosePred { float pose_pred[]; };
layout(std430, binding = 1) readonly buffer PoseCov { float pose_cov[]; };
layout(std430, binding = 2) readonly buffer LmMean { float lm_mean[]; };
layout(std430, binding = 3) readonly buffer LmCov { float lm_cov[]; };
layout(std430, binding = 4) readonly buffer LmAnchor { float lm_anchor[]; };
layout(std430, binding = 5) readonly buffer LmId { int lm_id[]; };
layout(std430, binding = 6) readonly buffer LmDesc { float lm_desc[]; };
layout(std430, binding = 7) buffer Assoc { int assoc[]; };
layout(std430, binding = 8) readonly buffer Z { float z[]; };
layout(std430, binding = 9) readonly buffer Ids { int ids[]; };
layout(std430, binding = 10) readonly buffer Desc { float desc[]; };
uniform int K;
uniform int k_begin;  // this dispatch's observations: [k_begin, k_end) (a software rasterizer caps a shader's
uniform int k_end;    // loop iterations, so the host splits large steps)

#define ASSOC_WRITABLE
#include "device:measure.h"
#include "device:associate.h"

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    associate_particle(m, k_begin, k_end);
}
