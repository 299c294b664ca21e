// One step of FB5's inclusive scan (Hillis-Steele, in particle order): cdf(i) = in(i) + in(i - offset) for
// i >= offset, on 64-bit integers in RG32UI (add64 of slamcore/device/prelude.glsl.h), ping-pong between two
// textures; log2 M steps scan the weights exactly, so the result does not depend on the order of additions.

uniform usampler2D t_in;
uniform int offset;
layout(location = 0) out uvec4 o;

void main() {
    if (!locate()) discard;
    int i = frag_m;
    uvec2 v = texelFetch(t_in, texel(i, 0), 0).xy;
    if (i >= offset) v = add64(v, texelFetch(t_in, texel(i - offset, 0), 0).xy);
    o = uvec4(v, 0u, 0u);
}
