// A particle pass after FB3's or FB4's map pass: lm_count recounted from lm_id, and what the block reports a
// particle in a second target (summed and min-reduced by reduce.glsl): FB3 (BLOCK 3) the slots it freed; FB4
// (BLOCK 4) the new landmarks beyond the free slots, with the particle's index where it has some.

uniform int K;
layout(location = 0) out ivec4 o_count;
layout(location = 1) out ivec4 o_report;

void main() {
    if (!locate()) discard;
    int m = frag_m;
    int count = 0;
    for (int j = 0; j < L; ++j) count += AT(lm_id, j) != FREE ? 1 : 0;
    int before = AT(lm_count, 0);  // the pass writes lm_count's other texture
    o_count = ivec4(count, 0, 0, 0);
#if BLOCK == 3
    o_report = ivec4(before - count, 0x7FFFFFFF, 0, 0);
#else
    int fresh = 0;
    for (int k = 0; k < K; ++k) fresh += AT(assoc, k) == NEW ? 1 : 0;
    int drops = max(0, fresh - (L - before));
    o_report = ivec4(drops, drops > 0 ? m : 0x7FFFFFFF, 0, 0);
#endif
}
