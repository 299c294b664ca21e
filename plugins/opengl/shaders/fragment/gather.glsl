// FB5's gather in fragment mode: texel (m, t) of a field's plane = texel (ancestor(m), t) of its other texture,
// for every tile t (T: vec4 or ivec4, S: the sampler type).

uniform S t_src;
layout(location = 0) out T o;

void main() {
    if (!locate()) discard;
    o = texelFetch(t_src, texel(ancestor_of(frag_m), frag_t), 0);
}
