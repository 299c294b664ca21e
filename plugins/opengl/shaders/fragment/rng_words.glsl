// Philox4x32-10 words of the counters in t_counters (one RGBA32UI texel each), for the test that compares them
// with slamcore.rng bit for bit under GLSL 3.30 (16-bit halves) and 4.30 (umulExtended).

uniform usampler2D t_counters;
uniform uint k0;
uniform uint k1;
layout(location = 0) out uvec4 o_words;

void main() { o_words = philox(texelFetch(t_counters, ivec2(gl_FragCoord.xy), 0), k0, k1); }
