// One level of the 2 x 2 reduction pyramid (the paper's section 3.6): texel (x, y) combines texels (2x..2x+1,
// 2y..2y+1) of the level below (in_size texels; on level 0, the particle grid, texels of particles >= M are left
// out). OP 0: max of .r (FB5's max log weight); OP 1: sums of .rg (sum exp, sum exp^2); OP 2: sum of .r and min
// of .g, integers (FB3's freed slots, FB4's drops and the first particle with one).

uniform ivec2 in_size;
uniform int level0;
#if OP == 2
uniform isampler2D t_in;
layout(location = 0) out ivec4 o;
#else
uniform sampler2D t_in;
layout(location = 0) out vec4 o;
#endif

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
#if OP == 0
    vec4 acc = vec4(uintBitsToFloat(0xFF800000u), 0.0, 0.0, 0.0);
#elif OP == 1 || OP == 3
    vec4 acc = vec4(0.0);
#else
    ivec4 acc = ivec4(0, 0x7FFFFFFF, 0, 0);
#endif
    for (int d = 0; d < 4; ++d) {
        ivec2 q = 2 * p + ivec2(d & 1, d >> 1);
        if (q.x >= in_size.x || q.y >= in_size.y || (level0 == 1 && q.x + q.y * GRID_W >= M)) continue;
#if OP == 0
        acc.r = max(acc.r, texelFetch(t_in, q, 0).r);
#elif OP == 1
        acc.rg += texelFetch(t_in, q, 0).rg;
#elif OP == 3
        acc += texelFetch(t_in, q, 0);
#else
        ivec4 v = texelFetch(t_in, q, 0);
        acc.r += v.r;
        acc.g = min(acc.g, v.g);
#endif
    }
    o = acc;
}
