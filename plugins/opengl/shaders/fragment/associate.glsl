// Data association in fragment mode (the body is slamcore/device/associate.h). Known ids: one pass over every (particle,
// group of four observations) texel of assoc. Maximum likelihood decides the observations of a particle in turn,
// so a pass decides observations [k_begin, k_end) of one group; the slots taken by earlier observations come from
// the assoc of the passes before, and the other groups are copied.

uniform int K;
uniform int k_begin;
uniform int k_end;
layout(location = 0) out ivec4 o_assoc;

#include "device:measure.h"
#include "device:associate.h"

void main() {
    if (!locate()) discard;
    int m = frag_m, t = frag_t;
    ivec4 out_ = ivec4(NEW);
#if ASSOC_ML
    out_ = texelFetch(t_assoc, texel(m, t), 0);
    if (4 * t + 3 >= k_begin && 4 * t < k_end) {
        Taken taken = nothing_taken();
        for (int q = 0; q < k_begin; ++q) {
            int a = AT(assoc, q);
            if (a >= 0) taken.w[a >> 5] |= 1u << uint(a & 31);
        }
        for (int k = k_begin; k < k_end; ++k) {
            int a = assoc_ml(m, k, taken);
            if (a >= 0) taken.w[a >> 5] |= 1u << uint(a & 31);
            out_[k & 3] = a;
        }
    }
#else
    for (int i = 0; i < 4; ++i)
        if (4 * t + i < K) out_[i] = assoc_known(m, 4 * t + i);
#endif
    o_assoc = out_;
}
