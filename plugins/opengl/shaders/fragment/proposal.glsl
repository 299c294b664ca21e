// FB2 proposal in fragment mode: a particle pass writing pose and log_weight (the body is
// slamcore/device/proposal.h): a particle with matches adds their sequential log-likelihood (zero unless filter.weights
// is joint).

uniform int K;
uniform uint step;
uniform uint k0;
uniform uint k1;
layout(location = 0) out vec4 o_pose;
layout(location = 1) out vec4 o_log_weight;

#include "device:measure.h"
#include "device:proposal.h"

void main() {
    if (!locate()) discard;
    int m = frag_m;
    Proposed p = propose_particle(m, K, step, k0, k1);
    o_pose = vec4(p.matched ? p.drawn : vec3(AT(pose, 0), AT(pose, 1), AT(pose, 2)), 0.0);
    o_log_weight = vec4(AT(log_weight, 0) + p.log_lik, 0.0, 0.0, 0.0);
}
