// Data association (slamcore/reference/associate.py; as plugins/opencl/kernels/associate.cl): one invocation per
// particle. Known ids: the slot holding each id (the host marks repeated and negative ids -1: ignored), outliers
// beyond GATE_CHI2 marked GATED - slot. Maximum likelihood: each observation in turn takes the most likely occupied
// slot not taken by an earlier one if its log-likelihood is at least LOG_P0, else starts a new landmark.

layout(std430, binding = 0) readonly buffer PosePred { float pose_pred[]; };
layout(std430, binding = 1) readonly buffer PoseCov { float pose_cov[]; };
layout(std430, binding = 2) readonly buffer LmMean { float lm_mean[]; };
layout(std430, binding = 3) readonly buffer LmCov { float lm_cov[]; };
layout(std430, binding = 4) readonly buffer LmId { int lm_id[]; };
layout(std430, binding = 5) readonly buffer LmDesc { float lm_desc[]; };
layout(std430, binding = 6) buffer Assoc { int assoc[]; };
layout(std430, binding = 7) readonly buffer Z { float z[]; };
layout(std430, binding = 8) readonly buffer Ids { int ids[]; };
layout(std430, binding = 9) readonly buffer Desc { float desc[]; };
uniform int K;

#include "predicted.glsl"

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
#if ASSOC_ML
    for (int k = 0; k < K; ++k) {
        float best = -1.0 / 0.0;
        int arg = 0;
        for (int j = 0; j < L; ++j) {
            if (AT(lm_id, j) == FREE) continue;
            bool taken = false;
            for (int q = 0; q < k; ++q) taken = taken || AT(assoc, q) == j;
            if (taken) continue;
#if E > 0
            if (abs(AT(lm_desc, j) - desc[k]) > DESC_GATE) continue;
#endif
            float zr, zb, S0, S1, S2;
            predicted(m, j, zr, zb, S0, S1, S2);
            float ll = loglik2(z[2 * k] - zr, wrap(z[2 * k + 1] - zb), S0, S1, S2);
            if (ll > best) { best = ll; arg = j; }
        }
        AT(assoc, k) = best >= LOG_P0 ? arg : NEW;
    }
#else
    for (int k = 0; k < K; ++k) {
        int id = ids[k];
        int slot = NEW;
        if (id < 0) slot = IGNORED;
        else
            for (int j = 0; j < L; ++j)
                if (AT(lm_id, j) == id) { slot = j; break; }
#if HAS_GATE
        if (slot >= 0) {
            float zr, zb, S0, S1, S2, i00, i01, i11;
            predicted(m, slot, zr, zb, S0, S1, S2);
            float n0 = z[2 * k] - zr, n1 = wrap(z[2 * k + 1] - zb);
            inv_sym2(S0, S1, S2, i00, i01, i11);
            if (n0 * n0 * i00 + 2.0 * n0 * n1 * i01 + n1 * n1 * i11 > GATE_CHI2) slot = GATED - slot;
        }
#endif
        AT(assoc, k) = slot;
    }
#endif
}
