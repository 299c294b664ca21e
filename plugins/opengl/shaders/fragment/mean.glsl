// The estimate in fragment mode, after the max pyramid over log_weight (t_max: its 1 x 1 top): a particle pass
// writing pose_terms (slamcore/device/resample.h: w (x, y, sin theta, cos theta)) and (w, 0, 0, 0),
// w = exp(lw - max), for two sum pyramids; the host divides the first top by the second's w and takes atan2 of the
// heading's sums.

#include "device:resample.h"

uniform sampler2D t_max;
layout(location = 0) out vec4 o_pose;
layout(location = 1) out vec4 o_w;

void main() {
    if (!locate()) discard;
    int m = frag_m;
    float w = weight_terms(AT(log_weight, 0), texelFetch(t_max, ivec2(0), 0).r).x;
    o_pose = pose_terms(w, AT(pose, 0), AT(pose, 1), AT(pose, 2));
    o_w = vec4(w, 0.0, 0.0, 0.0);
}
