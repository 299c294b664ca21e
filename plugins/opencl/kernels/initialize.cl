// FB4 landmark initialization (slamcore.blocks.initialize; reference slamcore/reference/initialize.py): one
// work-item per particle. The r-th new observation of a particle takes the r-th slot in the order free slots by
// index, then occupied slots by existence counter (least seen first), ties by index, all decided on the map as it
// was before this block; ranks beyond the free slots are counted in counters[1] (the first such particle in
// counters[2]), ranks beyond L are dropped. The landmark is the measurement model's initialization at the sampled
// pose (meas_initialize in measure.cl).

#define MAX_NEW 256

__kernel void fb4_initialize(__global const float *pose, __global float *lm_mean, __global float *lm_cov,
                             __global float *lm_anchor, __global long *lm_id, __global int *lm_exist, __global int *lm_count,
                             __global float *lm_desc, __global const int *assoc, __global const float *z,
                             __global const long *ids, __global const float *desc, const int K,
                             const long id_base, __global int *counters) {
    const int m = get_global_id(0);
    if (m >= M) return;
    int picked[MAX_NEW];
    int kk[MAX_NEW];
    int nnew = 0, occupied = 0;
    for (int j = 0; j < L; ++j) occupied += AT(lm_id, j) != FREE;
    for (int k = 0; k < K && nnew < MAX_NEW; ++k) {
        if (AT(assoc, k) != NEW) continue;
        int rank = nnew;
        if (rank >= L - occupied) {
            atomic_add(&counters[1], 1);
            atomic_min(&counters[2], m);
        }
        if (rank >= L) continue;
        // argmin of the key (free: -L + j; occupied: (exist + 2^31) L + j) over the slots not picked yet
        long best_key = LONG_MAX;
        int best = 0;
        for (int j = 0; j < L; ++j) {
            bool used = false;
            for (int q = 0; q < nnew; ++q) used = used || picked[q] == j;
            if (used) continue;
            long key = AT(lm_id, j) == FREE ? (long)(j - L) : ((long)AT(lm_exist, j) + 2147483648L) * L + j;
            if (key < best_key) { best_key = key; best = j; }
        }
        picked[nnew] = best;
        kk[nnew] = k;
        nnew += 1;
    }
    const float x = AT(pose, 0), y = AT(pose, 1), th = AT(pose, 2);
    for (int i = 0; i < nnew; ++i) {
        int j = picked[i], k = kk[i];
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
        AT(lm_exist, j) = EXIST_INIT;
    }
    if (nnew) {
        int count = 0;
        for (int j = 0; j < L; ++j) count += AT(lm_id, j) != FREE;
        AT(lm_count, 0) = count;
    }
}
