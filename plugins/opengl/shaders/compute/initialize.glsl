// FB4 landmark initialization in compute mode (slamcore/reference/initialize.py; as
// plugins/opencl/kernels/initialize.cl): one invocation per particle. The r-th new observation takes the r-th slot in the order free slots by index, then
// occupied slots by existence counter (least seen first), ties by index, decided on the map before this block.
// The landmark is the measurement model's initialization at the sampled pose (meas_initialize in measure.glsl).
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
#include "measure.glsl"

// Free slots go first, in index order (one moving pointer); once the map is full, the least-seen slot not written
// in this block. Written slots are marked WRITTEN in lm_exist (counters are >= 0 otherwise) until the end.
#define WRITTEN (-1)

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    int rank = 0, occupied = 0, next_free = 0;
    for (int j = 0; j < L; ++j) occupied += AT(lm_id, j) != FREE ? 1 : 0;
    float x = AT(pose, 0), y = AT(pose, 1), th = AT(pose, 2);
    for (int k = 0; k < K; ++k) {
        if (AT(assoc, k) != NEW) continue;
        if (rank >= L - occupied) { atomicAdd(counters[1], 1); atomicMin(counters[2], m); }
        int r = rank++;
        if (r >= L) continue;
        int j = 0;
        if (r < L - occupied) {  // the next free slot by index: one pass over the slots for all of them
            while (AT(lm_id, next_free) != FREE) ++next_free;
            j = next_free++;
        } else {  // the map is full: the least-seen occupied slot (ties by index) not written in this block
            int best_e = 0x7FFFFFFF;
            for (int i = 0; i < L; ++i) {
                int e = AT(lm_exist, i);
                if (e != WRITTEN && e < best_e) { best_e = e; j = i; }
            }
        }
        Landmark l;
        meas_initialize(x, y, th, Z(2 * k), Z(2 * k + 1), l);
        store_lm(m, j, l);
        for (int q = 0; q < LA; ++q) AT(lm_anchor, LA * j + q) = l.a[q];
#if E > 0
        AT(lm_desc, j) = DESC(k);
#endif
#if ASSOC_ML
        AT(lm_id, j) = id_base + k;
#else
        AT(lm_id, j) = IDS(k);
#endif
        AT(lm_exist, j) = WRITTEN;
    }
    if (rank > 0) {
        int count = 0;
        for (int j = 0; j < L; ++j) {
            if (AT(lm_exist, j) == WRITTEN) AT(lm_exist, j) = EXIST_INIT;
            count += AT(lm_id, j) != FREE ? 1 : 0;
        }
        AT(lm_count, 0) = count;
    }
}
