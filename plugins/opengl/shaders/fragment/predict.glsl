// FB1 prediction in fragment mode: a particle pass (the body is slamcore/device/motion.h) writing pose, pose_pred and the
// three planes of pose_cov.

uniform int n;
uniform uint step;
uniform uint k0;
uniform uint k1;
layout(location = 0) out vec4 o_pose;
layout(location = 1) out vec4 o_pose_pred;
layout(location = 2) out vec4 o_cov0;
layout(location = 3) out vec4 o_cov1;
layout(location = 4) out vec4 o_cov2;

#define READINGS_PARAMS
#include "device:motion.h"

void main() {
    if (!locate()) discard;
    int m = frag_m;
    Predicted p = predict_particle(m, vec3(AT(pose, 0), AT(pose, 1), AT(pose, 2)), n, step, k0, k1);
    o_pose = vec4(p.drawn, 0.0);
    o_pose_pred = vec4(p.mean, 0.0);
    o_cov0 = vec4(p.R[0], p.R[1], p.R[2], p.R[3]);
    o_cov1 = vec4(p.R[4], p.R[5], p.R[6], p.R[7]);
    o_cov2 = vec4(p.R[8], 0.0, 0.0, 0.0);
}
