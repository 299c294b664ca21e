// Data association of particle m's observation k (slamcore/reference/associate.py), for both APIs. Known ids:
// the slot holding the id (the host marks repeated and negative ids -1: ignored), an outlier beyond GATE_CHI2
// marked GATED - slot. Maximum likelihood: the most likely occupied slot not taken by an earlier observation
// (`taken`: one bit a slot) if its log-likelihood is at least LOG_P0, else a new landmark.

#include "device:predicted.h"

#define TAKEN_WORDS ((L + 31) / 32)
DEFSTRUCT(Taken) { uint w[TAKEN_WORDS]; };

FN Taken nothing_taken() {
    Taken t;
    for (int i = 0; i < TAKEN_WORDS; ++i) t.w[i] = 0u;
    return t;
}

FN bool is_taken(Taken t, int j) { return ((t.w[j >> 5] >> U32(j & 31)) & 1u) != 0u; }

// the slot observation k takes under maximum likelihood (NEW for a new landmark); the caller marks it taken
FN int assoc_ml(PREDICTED_PARAMS GPTR(const ID_T, lm_id) GPTR(const float, lm_desc) GPTR(const float, z)
                GPTR(const float, desc) int m, int k, Taken taken) {
    float best = NEG_INF;
    int arg = 0;
    for (int j = 0; j < L; ++j) {
        if (AT(lm_id, j) == FREE || is_taken(taken, j)) continue;
#if E > 0
        if (FABS(AT(lm_desc, j) - DESC(k)) > DESC_GATE) continue;
#endif
        Predicted2 p = predicted(PREDICTED_ARGS m, j);
        V2 n = meas_innovation(Z(2 * k), Z(2 * k + 1), p.z);
        float ll = loglik2(n.x, n.y, p.S.x, p.S.y, p.S.z);
        if (ll > best) { best = ll; arg = j; }
    }
    return best >= LOG_P0 ? arg : NEW;
}

// the slot of observation k's known id: NEW when no slot holds it, IGNORED for a negative id, GATED - slot for
// an outlier beyond the gate
FN int assoc_known(PREDICTED_PARAMS GPTR(const ID_T, lm_id) GPTR(const float, z) GPTR(const ID_T, ids) int m,
                   int k) {
    ID_T id = IDS(k);
    if (id < 0) return IGNORED;
    int slot = NEW;
    for (int j = 0; j < L; ++j)
        if (AT(lm_id, j) == id) { slot = j; break; }
#if HAS_GATE
    if (slot >= 0) {
        Predicted2 p = predicted(PREDICTED_ARGS m, slot);
        V2 n = meas_innovation(Z(2 * k), Z(2 * k + 1), p.z);
        if (mahalanobis2(n.x, n.y, inv_sym2(p.S.x, p.S.y, p.S.z)) > GATE_CHI2) slot = GATED - slot;
    }
#endif
    return slot;
}

#define ASSOC_ML_ARGS PREDICTED_ARGS GARG(lm_id) GARG(lm_desc) GARG(z) GARG(desc)
#define ASSOC_KNOWN_ARGS PREDICTED_ARGS GARG(lm_id) GARG(z) GARG(ids)

#ifdef ASSOC_WRITABLE
// observations [k_begin, k_end) of particle m (the earlier ones' slots are taken under maximum likelihood); for
// the kernels that write assoc directly (OpenCL, compute mode: the fragment mode writes a pass's outputs)
FN void associate_particle(PREDICTED_PARAMS GPTR(const ID_T, lm_id) GPTR(const float, lm_desc) GPTR(int, assoc)
                           GPTR(const float, z) GPTR(const ID_T, ids) GPTR(const float, desc) int m, int k_begin,
                           int k_end) {
#if ASSOC_ML
    Taken taken = nothing_taken();
    for (int q = 0; q < k_begin; ++q) {
        int a = AT(assoc, q);
        if (a >= 0) taken.w[a >> 5] |= 1u << U32(a & 31);
    }
    for (int k = k_begin; k < k_end; ++k) {
        int a = assoc_ml(ASSOC_ML_ARGS m, k, taken);
        if (a >= 0) taken.w[a >> 5] |= 1u << U32(a & 31);
        AT(assoc, k) = a;
    }
#else
    for (int k = k_begin; k < k_end; ++k) AT(assoc, k) = assoc_known(ASSOC_KNOWN_ARGS m, k);
#endif
}
#endif
