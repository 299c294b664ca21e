// FB2 proposal in fragment mode: a particle pass writing pose (the body is ../proposal.glsl).

uniform int K;
uniform uint step;
uniform uint k0;
uniform uint k1;
layout(location = 0) out vec4 o_pose;

#include "proposal.glsl"

void main() {
    if (!locate()) discard;
    int m = frag_m;
    vec3 s;
    if (!propose_particle(m, K, step, k0, k1, s)) s = vec3(AT(pose, 0), AT(pose, 1), AT(pose, 2));
    o_pose = vec4(s, 0.0);
}
