// FB5's ancestors in fragment mode, one particle a fragment; the math is slamcore/device/resample.h, the 64-bit
// cumulative sums RG32UI textures. STAGE 0: systematic, stratified or multinomial (scheme). STAGE 1: residual,
// part 1 (a particle pass): copies and residuals. STAGE 2: residual, part 2. In a pipelined step N_eff (t_neff)
// >= neff_min keeps every particle: each is its own ancestor (neff_min is +inf otherwise).

#define CDF(name) usampler2D name,
#define CDF_AT(name, i) texelFetch(name, texel(i, 0), 0).xy
#include "device:resample.h"

uniform usampler2D t_cdf;    // STAGE 0: the weights' cdf; STAGE 1: the weights' cdf; STAGE 2: the copies' cdf
uniform usampler2D t_q;      // STAGE 1: the quantised weights; STAGE 2: the residuals' cdf
uniform uint step;
uniform uint k0;
uniform uint k1;
uniform int scheme;
uniform sampler2D t_neff;
uniform float neff_min;
#if STAGE == 1
layout(location = 0) out uvec4 o_copies;
layout(location = 1) out uvec4 o_resid;
#else
layout(location = 0) out ivec4 o_ancestor;
#endif

void main() {
    if (!locate()) discard;
    int j = frag_m;
#if STAGE == 1
    Split s = split_weight(CDF_AT(t_q, j), CDF_AT(t_cdf, M - 1));
    o_copies = uvec4(s.copies, 0u, 0u);
    o_resid = uvec4(s.resid, 0u, 0u);
#else
    if (texelFetch(t_neff, ivec2(0), 0).r >= neff_min) o_ancestor = ivec4(j, 0, 0, 0);
#if STAGE == 0
    else o_ancestor = ivec4(draw_ancestor(t_cdf, scheme, j, step, k0, k1), 0, 0, 0);
#else
    else o_ancestor = ivec4(residual_ancestor(t_cdf, t_q, j, step, k0, k1), 0, 0, 0);
#endif
#endif
}
