// FB5 in fragment mode, after the max pyramid (t_max: its 1 x 1 top) and, with STAGE 1, the sum pyramid (t_sums:
// sum exp(lw - max), sum exp(2 (lw - max))).
// STAGE 0, a particle pass: (exp(lw - max), its square) for the sum pyramid.
// STAGE 1, a particle pass: lw -= log-sum-exp; ancestor = own index; the weight quantised for the scan.

uniform sampler2D t_max;
uniform sampler2D t_sums;
#if STAGE == 0
layout(location = 0) out vec4 o_e;
#else
layout(location = 0) out vec4 o_log_weight;
layout(location = 1) out ivec4 o_ancestor;
layout(location = 2) out uvec4 o_q;
#include "fragment/u64.glsl"
#endif

void main() {
    if (!locate()) discard;
    int m = frag_m;
    float top = texelFetch(t_max, ivec2(0), 0).r;
#if STAGE == 0
    float e = exp(AT(log_weight, 0) - top);
    o_e = vec4(e, e * e, 0.0, 0.0);
#else
    float v = AT(log_weight, 0) - (top + log(texelFetch(t_sums, ivec2(0), 0).r));
    o_log_weight = vec4(v, 0.0, 0.0, 0.0);
    o_ancestor = ivec4(m, 0, 0, 0);
    o_q = uvec4(quantise(exp(v)), 0u, 0u);
#endif
}
