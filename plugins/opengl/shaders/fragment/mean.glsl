// The estimate in fragment mode, after the max pyramid over log_weight (t_max: its 1 x 1 top): a particle pass
// writing w (x, y, sin theta, cos theta) and (w, 0, 0, 0), w = exp(lw - max), for two sum pyramids; the host
// divides the first top by the second's w and takes atan2 of the heading's sums.

uniform sampler2D t_max;
layout(location = 0) out vec4 o_pose;
layout(location = 1) out vec4 o_w;

void main() {
    if (!locate()) discard;
    int m = frag_m;
    float w = exp(AT(log_weight, 0) - texelFetch(t_max, ivec2(0), 0).r);
    float th = AT(pose, 2);
    o_pose = w * vec4(AT(pose, 0), AT(pose, 1), sin(th), cos(th));
    o_w = vec4(w, 0.0, 0.0, 0.0);
}
