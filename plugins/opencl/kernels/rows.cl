// One particle's entries of a field, copied together into `out` from word `first` on, so that reading a particle's
// fields is one contiguous copy: a strided rectangle of one element a row (what `download_particle` read before) is
// a copy a row on NVIDIA's runtime, 0.3 ms for the health check's four fields on an H100. In 32-bit words, `words`
// an element (an int64 field has two); element (r, m) is at r * M + m (common.cl).
__kernel void particle_row(__global const uint *field, __global uint *out, const int R, const int m,
                           const int first, const int words) {
    int i = get_global_id(0);
    if (i >= R * words) return;
    int r = i / words, w = i - r * words;
    out[first + i] = field[(r * M + m) * words + w];
}
