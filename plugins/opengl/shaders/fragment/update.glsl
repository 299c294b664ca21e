// FB3's map in fragment mode: a (particle, slot) pass. The slot's observation (if any) updates it in Joseph form
// at the sampled pose (slamcore/device/estimate.h), and its existence counter is settled; a slot whose counter falls below
// 0 is freed. Targets: lm_mean, the planes of lm_cov, lm_id, lm_exist.

uniform int K;

#include "device:measure.h"
#include "device:estimate.h"
#include "fragment/lm_out.glsl"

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
    write_lm(l, id, e);
}
