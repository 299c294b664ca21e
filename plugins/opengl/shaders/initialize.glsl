// FB4 landmark initialization (slamcore/reference/initialize.py; as plugins/opencl/kernels/initialize.cl): one
// invocation per particle. The r-th new observation takes the r-th slot in the order free slots by index, then
// occupied slots by existence counter (least seen first), ties by index, decided on the map before this block.
// Landmark ids are int32 here (GLSL has no 64-bit integers without an extension): the host refuses larger ones.
// counters[1] counts new landmarks beyond the free slots, counters[2] the first particle that had one.

layout(std430, binding = 0) readonly buffer Pose { float pose[]; };
layout(std430, binding = 1) buffer LmMean { float lm_mean[]; };
layout(std430, binding = 2) buffer LmCov { float lm_cov[]; };
layout(std430, binding = 3) buffer LmId { int lm_id[]; };
layout(std430, binding = 4) buffer LmExist { int lm_exist[]; };
layout(std430, binding = 5) buffer LmCount { int lm_count[]; };
layout(std430, binding = 6) buffer LmDesc { float lm_desc[]; };
layout(std430, binding = 7) readonly buffer Assoc { int assoc[]; };
layout(std430, binding = 8) readonly buffer Z { float z[]; };
layout(std430, binding = 9) readonly buffer Ids { int ids[]; };
layout(std430, binding = 10) readonly buffer Desc { float desc[]; };
layout(std430, binding = 11) buffer Counters { int counters[]; };
uniform int K;
uniform int id_base;

#define MAX_NEW 64

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    int picked[MAX_NEW];
    int kk[MAX_NEW];
    int nnew = 0, occupied = 0;
    for (int j = 0; j < L; ++j) occupied += AT(lm_id, j) != FREE ? 1 : 0;
    for (int k = 0; k < K && nnew < MAX_NEW; ++k) {
        if (AT(assoc, k) != NEW) continue;
        int rank = nnew;
        if (rank >= L - occupied) { atomicAdd(counters[1], 1); atomicMin(counters[2], m); }
        if (rank >= L) continue;
        // key: free slots j - L; occupied (exist, j) in lexicographic order
        int best = -1, best_e = 0;
        bool best_free = false;
        for (int j = 0; j < L; ++j) {
            bool used = false;
            for (int q = 0; q < nnew; ++q) used = used || picked[q] == j;
            if (used) continue;
            bool fr = AT(lm_id, j) == FREE;
            int e = AT(lm_exist, j);
            bool better = best < 0 || (fr && !best_free) || (!fr && !best_free && e < best_e);
            if (better) { best = j; best_free = fr; best_e = e; }
        }
        picked[nnew] = best;
        kk[nnew] = k;
        nnew += 1;
    }
    float x = AT(pose, 0), y = AT(pose, 1), th = AT(pose, 2);
    float c0 = cos(th), s0 = sin(th);
    float px = x + OX * c0 - OY * s0, py = y + OX * s0 + OY * c0;
    for (int i = 0; i < nnew; ++i) {
        int j = picked[i], k = kk[i];
        float r = z[2 * k], phi = th + YAW + z[2 * k + 1];
        float c = cos(phi), s = sin(phi);
        AT(lm_mean, 2 * j) = px + r * c;
        AT(lm_mean, 2 * j + 1) = py + r * s;
        float v00 = c * c * Q0 + r * r * s * s * Q1, v01 = c * s * Q0 - r * r * s * c * Q1;
        float v11 = s * s * Q0 + r * r * c * c * Q1;
        AT(lm_cov, 4 * j) = v00; AT(lm_cov, 4 * j + 1) = v01; AT(lm_cov, 4 * j + 2) = v01;
        AT(lm_cov, 4 * j + 3) = v11;
#if E > 0
        AT(lm_desc, j) = desc[k];
#endif
#if ASSOC_ML
        AT(lm_id, j) = id_base + k;
#else
        AT(lm_id, j) = ids[k];
#endif
        AT(lm_exist, j) = EXIST_INIT;
    }
    if (nnew > 0) {
        int count = 0;
        for (int j = 0; j < L; ++j) count += AT(lm_id, j) != FREE ? 1 : 0;
        AT(lm_count, 0) = count;
    }
}
