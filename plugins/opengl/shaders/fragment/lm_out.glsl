// The outputs of a (particle, slot) pass that writes a slot's landmark (FB3's update, FB4): lm_mean, lm_id,
// lm_exist and the planes of lm_cov at locations 0-3 (0-5 for the camera), in the order fragment.py attaches them.

layout(location = 0) out vec4 o_mean;
layout(location = 1) out ivec4 o_id;
layout(location = 2) out ivec4 o_exist;
layout(location = 3) out vec4 o_cov0;
#if LD == 3
layout(location = 4) out vec4 o_cov1;
layout(location = 5) out vec4 o_cov2;
#endif

void write_lm(Landmark l, int id, int e) {
    o_id = ivec4(id, 0, 0, 0);
    o_exist = ivec4(e, 0, 0, 0);
#if LD == 3
    o_mean = vec4(l.mu[0], l.mu[1], l.mu[2], 0.0);
    o_cov0 = vec4(l.C[0], l.C[1], l.C[2], l.C[3]);
    o_cov1 = vec4(l.C[4], l.C[5], l.C[6], l.C[7]);
    o_cov2 = vec4(l.C[8], 0.0, 0.0, 0.0);
#else
    o_mean = vec4(l.mu[0], l.mu[1], 0.0, 0.0);
    o_cov0 = vec4(l.C[0], l.C[1], l.C[2], l.C[3]);
#endif
}
