// FB4 landmark initialization (slamcore.blocks.initialize; reference slamcore/reference/initialize.py): one
// work-item per particle. The r-th new observation of a particle takes the r-th slot in the order free slots by
// index, then occupied slots by existence counter (least seen first), ties by index, all decided on the map as it
// was before this block; ranks beyond the free slots are counted in counters[1] (the first such particle in
// counters[2]), ranks beyond L are dropped. The landmark is the measurement model's initialization at the sampled
// pose (meas_initialize in measure.cl).

// Free slots go first, in index order (one moving pointer); once the map is full, the least-seen slot not written
// in this block. Written slots are marked WRITTEN in lm_exist (counters are >= 0 otherwise) until the end.
#define WRITTEN (-1)

__kernel void fb4_initialize(__global const float *pose, __global float *lm_mean, __global float *lm_cov,
                             __global float *lm_anchor, __global long *lm_id, __global int *lm_exist,
                             __global int *lm_count, __global float *lm_desc, __global const int *assoc,
                             __global const float *z, __global const long *ids, __global const float *desc,
                             const int K, const long id_base, __global int *counters) {
    const int m = get_global_id(0);
    if (m >= M) return;
    int rank = 0, occupied = 0, next_free = 0;
    for (int j = 0; j < L; ++j) occupied += AT(lm_id, j) != FREE;
    const float x = AT(pose, 0), y = AT(pose, 1), th = AT(pose, 2);
    for (int k = 0; k < K; ++k) {
        if (AT(assoc, k) != NEW) continue;
        if (rank >= L - occupied) {
            atomic_add(&counters[1], 1);
            atomic_min(&counters[2], m);
        }
        int r = rank++;
        if (r >= L) continue;
        int j = 0;
        if (r < L - occupied) {  // the next free slot by index: one pass over the slots for all of them
            while (AT(lm_id, next_free) != FREE) ++next_free;
            j = next_free++;
        } else {  // the map is full: the least-seen occupied slot (ties by index) not written in this block
            int best_e = INT_MAX;
            for (int i = 0; i < L; ++i) {
                int e = AT(lm_exist, i);
                if (e != WRITTEN && e < best_e) { best_e = e; j = i; }
            }
        }
        landmark l;
        meas_initialize(x, y, th, z[2 * k], z[2 * k + 1], &l);
        store_lm(lm_mean, lm_cov, m, j, &l);
        for (int q = 0; q < LA; ++q) AT(lm_anchor, LA * j + q) = l.a[q];
#if E
        AT(lm_desc, j) = desc[k];
#endif
#if ASSOC_ML
        AT(lm_id, j) = id_base + k;
#else
        AT(lm_id, j) = ids[k];
#endif
        AT(lm_exist, j) = WRITTEN;
    }
    if (rank) {
        int count = 0;
        for (int j = 0; j < L; ++j) {
            if (AT(lm_exist, j) == WRITTEN) AT(lm_exist, j) = EXIST_INIT;
            count += AT(lm_id, j) != FREE;
        }
        AT(lm_count, 0) = count;
    }
}
