// FB1 prediction in fragment mode: a particle pass (the body is ../predict.glsl) writing pose, pose_pred and the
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

#include "predict.glsl"

void main() {
    if (!locate()) discard;
    int m = frag_m;
    vec3 s, pred;
    float C[9];
    predict_particle(m, vec3(AT(pose, 0), AT(pose, 1), AT(pose, 2)), n, step, k0, k1, s, pred, C);
    o_pose = vec4(s, 0.0);
    o_pose_pred = vec4(pred, 0.0);
    o_cov0 = vec4(C[0], C[1], C[2], C[3]);
    o_cov1 = vec4(C[4], C[5], C[6], C[7]);
    o_cov2 = vec4(C[8], 0.0, 0.0, 0.0);
}
