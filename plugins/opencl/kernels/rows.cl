// One particle's entries of up to four fields in one launch, copied together into `out` (field i's from word
// first_i on), so that reading a particle's fields is one launch and one contiguous copy, one wait for them all
// (the health check's four fields every step). It replaced a strided rectangle copy a field, with a wait each; on
// the H100s' host the health check's read took 229-241 us before and 234-235 us after (benchmarks/host_split.py,
// docs/benchmarks.md "Two waits a step"), no change beyond the noise: that read costs the host its Python. In 32-bit
// words, `words_i` an element (an int64 field has two); element (r, m) is at r * M + m (common.cl). A field of
// R_i = 0 is not read. `m` < 0 reads the particle resample_one_group left in stats[5] (the highest final weight's):
// the rows read ahead with the step's end, before the host knows which particle is best.
#define ROW(f, R, first, words) \
    if (i < (R) * (words)) { int r = i / (words), w = i - r * (words); out[(first) + i] = f[(r * M + m) * (words) + w]; }
__kernel void particle_rows(__global const uint *f0, __global const uint *f1, __global const uint *f2,
                            __global const uint *f3, const int4 R, const int4 first, const int4 words,
                            const int m_given, __global const float *stats, __global uint *out) {
    int i = get_global_id(0);
    int m = m_given >= 0 ? m_given : as_int(stats[5]);
    if (m >= M) return;  // no particle there (every weight NaN)
    ROW(f0, R.s0, first.s0, words.s0)
    ROW(f1, R.s1, first.s1, words.s1)
    ROW(f2, R.s2, first.s2, words.s2)
    ROW(f3, R.s3, first.s3, words.s3)
}
