// FB5's ancestors in fragment mode, from the quantised weights' cumulative sums (as plugins/opencl/kernels/
// resample.cl, on uvec2 integers): a position p = (j + u) / M becomes floor((j + u) T / M) on the integer scale
// T = cdf(M - 1); the ancestor is the number of cumulative sums <= p (numpy's searchsorted, side right).
// STAGE 0: systematic (scheme 0), stratified (1), multinomial (2). STAGE 1: residual, part 1 (a particle pass):
// copies floor(M q / T) and residuals M q - copies T. STAGE 2: residual, part 2: output j < C (the copies' total)
// copies the particle whose copy range holds j; the rest draw from the residuals. In a pipelined step N_eff
// (t_neff) >= neff_min keeps every particle: each is its own ancestor (neff_min is +inf otherwise).

#include "fragment/u64.glsl"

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

uvec2 at(usampler2D s, int i) { return texelFetch(s, texel(i, 0), 0).xy; }

// the first index whose cumulative sum exceeds p, at most M - 1
int upper_bound(usampler2D cdf, uvec2 p) {
    int lo = 0, hi = M;
    while (lo < hi) {
        int mid = (lo + hi) >> 1;
        if (le64(at(cdf, mid), p)) lo = mid + 1; else hi = mid;
    }
    return min(lo, M - 1);
}

uint uniform_bits(uint j) { return ((philox(uvec4(j, 0u, 5u, step), k0, k1).x >> 9u) << 1u) | 1u; }  // 2^24 u

// floor(u T) of a uniform's 24-bit fraction U / 2^24 (u)
uvec2 scale_uniform(uint U, uvec2 T) { return shr96(mul32x64(U, T), 24u); }

void main() {
    if (!locate()) discard;
    int j = frag_m;
#if STAGE != 1
    if (texelFetch(t_neff, ivec2(0), 0).r >= neff_min) {
        o_ancestor = ivec4(j, 0, 0, 0);
        return;
    }
#endif
#if STAGE == 0
    uvec2 T = at(t_cdf, M - 1);
    uvec2 frac = scale_uniform(uniform_bits(scheme == 0 ? 0u : uint(j)), T);
    uvec3 jt = mul32x64(uint(j), T);
    uvec2 p = scheme == 2 ? frac : add64(div64(jt.xy, uvec2(uint(M), 0u)), div64(frac, uvec2(uint(M), 0u)));
    o_ancestor = ivec4(upper_bound(t_cdf, p), 0, 0, 0);
#elif STAGE == 1
    uvec2 T = at(t_cdf, M - 1), mq = mul32x64(uint(M), at(t_q, j)).xy, c = div64(mq, T);
    o_copies = uvec4(c, 0u, 0u);
    o_resid = uvec4(sub64(mq, mul32x64(c.x, T).xy), 0u, 0u);
#else
    uint C = at(t_cdf, M - 1).x;
    if (uint(j) < C) o_ancestor = ivec4(upper_bound(t_cdf, uvec2(uint(j), 0u)), 0, 0, 0);
    else o_ancestor = ivec4(upper_bound(t_q, scale_uniform(uniform_bits(uint(j) - C), at(t_q, M - 1))), 0, 0, 0);
#endif
}
