// FB4 landmark initialization in fragment mode: a (particle, slot) pass, with no scatter (a fragment writes only
// its own texel). The r-th new observation takes the r-th slot in the order free slots by index, then occupied
// slots by existence counter (least seen first), ties by index, decided on the map before this block, as the
// compute mode's moving pointer does: so a slot finds its rank among the free (or the occupied) slots, then the
// observation of that rank: O(L + K) a fragment at most, O(K) for the slots that take nothing (lm_count gives the
// free slots). The landmark is meas_initialize at the sampled pose.
// Targets: lm_mean, lm_id, lm_exist, the planes of lm_cov, then lm_anchor (camera) and lm_desc (E = 1).

uniform int K;
uniform int id_base;

#include "device:measure.h"
#include "fragment/lm_out.glsl"

#if LD == 3
#define LOC_ANCHOR 6
#define LOC_DESC 7
#else
#define LOC_ANCHOR 4
#define LOC_DESC 4
#endif
#if LA > 0
layout(location = LOC_ANCHOR) out vec4 o_anchor;
#endif
#if E > 0
layout(location = LOC_DESC) out vec4 o_desc;
#endif

void main() {
    if (!locate()) discard;
    int m = frag_m, j = frag_t;
    int id = AT(lm_id, j), e = AT(lm_exist, j);
    int fresh = 0;
    for (int k = 0; k < K; ++k) fresh += AT(assoc, k) == NEW ? 1 : 0;
    int free_slots = L - AT(lm_count, 0);
    // most slots of most steps take nothing: no new landmark, a free slot past the new ones, or an occupied slot
    // while free ones remain; only the others rank themselves (a loop over the lower slots, or over the map)
    int rank = L;
    if (id == FREE && fresh > 0) {
        rank = 0;
        for (int i = 0; i < j && rank < fresh; ++i) rank += AT(lm_id, i) == FREE ? 1 : 0;
    } else if (id != FREE && fresh > free_slots) {
        int seen_before = 0;
        for (int i = 0; i < L; ++i) {
            if (AT(lm_id, i) == FREE) continue;
            int ei = AT(lm_exist, i);
            seen_before += ei < e || (ei == e && i < j) ? 1 : 0;
        }
        rank = free_slots + seen_before;
    }
    int kk = -1, count = 0;
    for (int k = 0; k < K && kk < 0 && rank < fresh; ++k) {
        if (AT(assoc, k) != NEW) continue;
        if (count == rank) kk = k;
        count += 1;
    }
    Landmark l = load_lm(m, j);
    float desc = E > 0 ? AT(lm_desc, j) : 0.0;
    if (kk >= 0) {
        Landmark fresh_l = meas_initialize(AT(pose, 0), AT(pose, 1), AT(pose, 2), Z(2 * kk), Z(2 * kk + 1));
        l = fresh_l;
#if ASSOC_ML
        id = id_base + kk;
#else
        id = IDS(kk);
#endif
        e = EXIST_INIT;
#if E > 0
        desc = DESC(kk);
#endif
    }
    write_lm(l, id, e);
#if LA > 0
    o_anchor = vec4(l.a[0], l.a[1], l.a[2], 0.0);
#endif
#if E > 0
    o_desc = vec4(desc, 0.0, 0.0, 0.0);
#endif
}
