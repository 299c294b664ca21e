// FB2 proposal in fragment mode: a particle pass writing pose (the body is slamcore/device/proposal.h).

uniform int K;
uniform uint step;
uniform uint k0;
uniform uint k1;
layout(location = 0) out vec4 o_pose;

#include "device:measure.h"
#include "device:proposal.h"

void main() {
    if (!locate()) discard;
    int m = frag_m;
    Proposed p = propose_particle(m, K, step, k0, k1);
    o_pose = vec4(p.matched ? p.drawn : vec3(AT(pose, 0), AT(pose, 1), AT(pose, 2)), 0.0);
}
