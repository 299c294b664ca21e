// FB4 landmark initialization in compute mode: one invocation per particle (the body is
// slamcore/device/initialize.h).
// Landmark ids are int32 here (GLSL has no 64-bit integers without an extension): the host refuses larger ones.
// counters[1] counts new landmarks beyond the free slots, counters[2] the first particle that had one.

layout(std430, binding = 0) readonly buffer Pose { float pose[]; };
layout(std430, binding = 1) buffer LmMean { float lm_mean[]; };
layout(std430, binding = 2) buffer LmCov { float lm_cov[]; };
layout(std430, binding = 3) buffer LmAnchor { float lm_anchor[]; };
layout(std430, binding = 4) buffer LmId { int lm_id[]; };
layout(std430, binding = 5) buffer LmExist { int lm_exist[]; };
layout(std430, binding = 6) buffer LmCount { int lm_count[]; };
layout(std430, binding = 7) buffer LmDesc { float lm_desc[]; };
layout(std430, binding = 8) readonly buffer Assoc { int assoc[]; };
layout(std430, binding = 9) readonly buffer Z { float z[]; };
layout(std430, binding = 10) readonly buffer Ids { int ids[]; };
layout(std430, binding = 11) readonly buffer Desc { float desc[]; };
layout(std430, binding = 12) buffer Counters { int counters[]; };
uniform int K;
uniform int id_base;

#define LM_WRITABLE
#include "device:measure.h"
#include "device:initialize.h"

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    initialize_particle(m, K, id_base);
}
