// FB3's map in fragment mode: a (particle, slot) pass. The slot's observation (if any) updates it in Joseph form
// at the sampled pose (../estimate.glsl), and its existence counter is settled; a slot whose counter falls below
// 0 is freed. Targets: lm_mean, the planes of lm_cov, lm_id, lm_exist.

uniform int K;
layout(location = 0) out vec4 o_mean;
layout(location = 1) out ivec4 o_id;
layout(location = 2) out ivec4 o_exist;
layout(location = 3) out vec4 o_cov0;
#if LD == 3
layout(location = 4) out vec4 o_cov1;
layout(location = 5) out vec4 o_cov2;
#endif

#include "estimate.glsl"

void main() {
    if (!locate()) discard;
    int m = frag_m, j = frag_t;
    int id = AT(lm_id, j), e = AT(lm_exist, j);
    Landmark l = load_lm(m, j);
    if (id != FREE) {
        float x = AT(pose, 0), y = AT(pose, 1), th = AT(pose, 2);
        bool hit = false, seen = false;
        for (int k = 0; k < K; ++k) {
            int a = AT(assoc, k);
            if (a == j) { l = ekf_update(x, y, th, l, Z(2 * k), Z(2 * k + 1)); hit = true; }
            else if (a == GATED - j) seen = true;
        }
        e = settle_exist(e, hit, seen, !hit && !seen && meas_sees(x, y, th, l));
        if (e < 0) { id = FREE; e = 0; }
    }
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
