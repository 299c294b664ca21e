// Data association (slamcore/reference/associate.py; as plugins/opencl/kernels/associate.cl): one invocation per
// particle. Known ids: the slot holding each id (the host marks repeated and negative ids -1: ignored), outliers
// beyond GATE_CHI2 marked GATED - slot. Maximum likelihood: each observation in turn takes the most likely occupied
// slot not taken by an earlier one if its log-likelihood is at least LOG_P0, else starts a new landmark.

layout(std430, binding = 0) readonly buffer PosePred { float pose_pred[]; };
layout(std430, binding = 1) readonly buffer PoseCov { float pose_cov[]; };
layout(std430, binding = 2) readonly buffer LmMean { float lm_mean[]; };
layout(std430, binding = 3) readonly buffer LmCov { float lm_cov[]; };
layout(std430, binding = 4) readonly buffer LmAnchor { float lm_anchor[]; };
layout(std430, binding = 5) readonly buffer LmId { int lm_id[]; };
layout(std430, binding = 6) readonly buffer LmDesc { float lm_desc[]; };
layout(std430, binding = 7) buffer Assoc { int assoc[]; };
layout(std430, binding = 8) readonly buffer Z { float z[]; };
layout(std430, binding = 9) readonly buffer Ids { int ids[]; };
layout(std430, binding = 10) readonly buffer Desc { float desc[]; };
uniform int K;
uniform int k_begin;  // this dispatch's observations: [k_begin, k_end) (a software rasterizer caps a shader's
uniform int k_end;    // loop iterations, so the host splits large steps)

#include "predicted.glsl"

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
#if ASSOC_ML
    uint taken[(L + 31) / 32];  // slots matched by earlier observations, one bit each
    for (int i = 0; i < (L + 31) / 32; ++i) taken[i] = 0u;
    for (int q = 0; q < k_begin; ++q) {
        int a = AT(assoc, q);
        if (a >= 0) taken[a >> 5] |= 1u << (a & 31);
    }
    for (int k = k_begin; k < k_end; ++k) {
        float best = -1.0 / 0.0;
        int arg = 0;
        for (int j = 0; j < L; ++j) {
            if (AT(lm_id, j) == FREE || ((taken[j >> 5] >> (j & 31)) & 1u) != 0u) continue;
#if E > 0
            if (abs(AT(lm_desc, j) - desc[k]) > DESC_GATE) continue;
#endif
            vec2 zh;
            vec3 S = predicted(m, j, zh);
            vec2 n = meas_innovation(z[2 * k], z[2 * k + 1], zh);
            float ll = loglik2(n.x, n.y, S.x, S.y, S.z);
            if (ll > best) { best = ll; arg = j; }
        }
        bool match = best >= LOG_P0;
        if (match) taken[arg >> 5] |= 1u << (arg & 31);
        AT(assoc, k) = match ? arg : NEW;
    }
#else
    for (int k = k_begin; k < k_end; ++k) {
        int id = ids[k];
        int slot = NEW;
        if (id < 0) slot = IGNORED;
        else
            for (int j = 0; j < L; ++j)
                if (AT(lm_id, j) == id) { slot = j; break; }
#if HAS_GATE
        if (slot >= 0) {
            vec2 zh;
            float i00, i01, i11;
            vec3 S = predicted(m, slot, zh);
            vec2 n = meas_innovation(z[2 * k], z[2 * k + 1], zh);
            inv_sym2(S.x, S.y, S.z, i00, i01, i11);
            if (n.x * n.x * i00 + 2.0 * n.x * n.y * i01 + n.y * n.y * i11 > GATE_CHI2) slot = GATED - slot;
        }
#endif
        AT(assoc, k) = slot;
    }
#endif
}
