// FB4 landmark initialization of particle m (slamcore/reference/initialize.py), for OpenCL and the OpenGL
// compute mode (the fragment mode, which cannot scatter, ranks slots in a pass of its own). The r-th new
// observation takes the r-th slot in the order free slots by index, then occupied slots by existence counter
// (least seen first), ties by index, all decided on the map as it was before this block; ranks beyond the free
// slots are counted in counters[1] (the first such particle in counters[2]), ranks beyond L are dropped. The
// landmark is the measurement model's initialization at the sampled pose (meas_initialize).
//
// Free slots go first, in index order (one moving pointer); once the map is full, the least-seen slot not
// written in this block. Written slots are marked WRITTEN in lm_exist (counters are >= 0 otherwise) until the end.

#ifdef LM_WRITABLE
#define WRITTEN (-1)

FN void initialize_particle(GPTR(const float, pose) GPTR(float, lm_mean) GPTR(float, lm_cov)
                            GPTR(float, lm_anchor) GPTR(ID_T, lm_id) GPTR(int, lm_exist) GPTR(int, lm_count)
                            GPTR(float, lm_desc) GPTR(const int, assoc) GPTR(const float, z)
                            GPTR(const ID_T, ids) GPTR(const float, desc) GPTR(int, counters) int m, int K,
                            ID_T id_base) {
    int rank = 0, occupied = 0, next_free = 0;
    for (int j = 0; j < L; ++j) occupied += AT(lm_id, j) != FREE ? 1 : 0;
    float x = AT(pose, 0), y = AT(pose, 1), th = AT(pose, 2);
    for (int k = 0; k < K; ++k) {
        if (AT(assoc, k) != NEW) continue;
        if (rank >= L - occupied) { ATOMIC_ADD(counters, 1, 1); ATOMIC_MIN(counters, 2, m); }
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
        Landmark l = meas_initialize(x, y, th, Z(2 * k), Z(2 * k + 1));
        store_lm(GARG(lm_mean) GARG(lm_cov) m, j, l);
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
#endif
