// One particle's entries of a field's plane, for Backend.download_particle: texel t of a (TILES_X x rows) target
// is texel (pick_m, tile t) of the plane (T: vec4 or ivec4, S: the sampler type), so one small read moves them.

uniform S t_src;
uniform int pick_m;
layout(location = 0) out T o;

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    int t = p.x + p.y * TILES_X;
    if (t >= tiles) discard;
    o = texelFetch(t_src, texel(pick_m, t), 0);
}
