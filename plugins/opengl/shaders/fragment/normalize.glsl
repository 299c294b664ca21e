// FB5 in fragment mode, after the max pyramid (t_max: its 1 x 1 top) and, with STAGE 1, the sum pyramid (t_sums:
// s1, s2); the math is slamcore/device/resample.h.
// STAGE 0, a particle pass: weight_terms (exp(lw - max), its square) for the sum pyramid.
// STAGE 1, a particle pass: lw -= log-sum-exp; ancestor = own index; the weight quantised for the scan.

#include "device:resample.h"

uniform sampler2D t_max;
uniform sampler2D t_sums;
#if STAGE == 0
layout(location = 0) out vec4 o_e;
#else
layout(location = 0) out vec4 o_log_weight;
layout(location = 1) out ivec4 o_ancestor;
layout(location = 2) out uvec4 o_q;
#endif

void main() {
    if (!locate()) discard;
    int m = frag_m;
    float top = texelFetch(t_max, ivec2(0), 0).r;
#if STAGE == 0
    o_e = vec4(weight_terms(AT(log_weight, 0), top), 0.0, 0.0);
#else
    float v = AT(log_weight, 0) - log_sum_exp(top, texelFetch(t_sums, ivec2(0), 0).r);
    o_log_weight = vec4(v, 0.0, 0.0, 0.0);
    o_ancestor = ivec4(m, 0, 0, 0);
    o_q = uvec4(quantise(v), 0u, 0u);
#endif
}
