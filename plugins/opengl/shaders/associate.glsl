// Data association (slamcore/reference/associate.py; as plugins/opencl/kernels/associate.cl) of particle m's
// observation k. Known ids: the slot holding the id (the host marks repeated and negative ids -1: ignored), an
// outlier beyond GATE_CHI2 marked GATED - slot. Maximum likelihood: the most likely occupied slot not taken by an
// earlier observation (taken: one bit a slot) if its log-likelihood is at least LOG_P0, else a new landmark.

#include "predicted.glsl"

#define TAKEN_WORDS ((L + 31) / 32)

int assoc_ml(int m, int k, inout uint taken[TAKEN_WORDS]) {
    float best = -1.0 / 0.0;
    int arg = 0;
    for (int j = 0; j < L; ++j) {
        if (AT(lm_id, j) == FREE || ((taken[j >> 5] >> (j & 31)) & 1u) != 0u) continue;
#if E > 0
        if (abs(AT(lm_desc, j) - DESC(k)) > DESC_GATE) continue;
#endif
        vec2 zh;
        vec3 S = predicted(m, j, zh);
        vec2 n = meas_innovation(Z(2 * k), Z(2 * k + 1), zh);
        float ll = loglik2(n.x, n.y, S.x, S.y, S.z);
        if (ll > best) { best = ll; arg = j; }
    }
    bool match = best >= LOG_P0;
    if (match) taken[arg >> 5] |= 1u << (arg & 31);
    return match ? arg : NEW;
}

int assoc_known(int m, int k) {
    int id = IDS(k);
    int slot = NEW;
    if (id < 0) return IGNORED;
    for (int j = 0; j < L; ++j)
        if (AT(lm_id, j) == id) { slot = j; break; }
#if HAS_GATE
    if (slot >= 0) {
        vec2 zh;
        float i00, i01, i11;
        vec3 S = predicted(m, slot, zh);
        vec2 n = meas_innovation(Z(2 * k), Z(2 * k + 1), zh);
        inv_sym2(S.x, S.y, S.z, i00, i01, i11);
        if (n.x * n.x * i00 + 2.0 * n.x * n.y * i01 + n.y * n.y * i11 > GATE_CHI2) slot = GATED - slot;
    }
#endif
    return slot;
}
