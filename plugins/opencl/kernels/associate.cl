// Data association (slamcore.blocks.associate; reference slamcore/reference/associate.py): one work-item per
// particle. Known ids: the slot holding each id (the host has marked repeated and negative ids -1: ignored),
// outliers beyond GATE_CHI2 marked GATED - slot. Maximum likelihood: each observation in turn takes the most likely
// occupied slot not taken by an earlier one, if its log-likelihood is at least LOG_P0, else starts a new landmark.

// the predicted observation of slot j at the predicted pose and its covariance H_s R H_s^T + H_m Sigma_j H_m^T + Q
inline void predicted(__global const float *pose_pred, __global const float *pose_cov,
                      __global const float *lm_mean, __global const float *lm_cov, int m, int j,
                      float *zr, float *zb, float *S0, float *S1, float *S2) {
    float Hm[4], Hs[6], R[6], a0, a1, a2, b0, b1, b2;
    rb_terms(AT(pose_pred, 0), AT(pose_pred, 1), AT(pose_pred, 2), AT(lm_mean, 2 * j), AT(lm_mean, 2 * j + 1),
             zr, zb, Hm, Hs);
    load_cov3(pose_cov, m, R);
    quad23(Hs, R, &a0, &a1, &a2);
    quad2(Hm, AT(lm_cov, 4 * j), AT(lm_cov, 4 * j + 1), AT(lm_cov, 4 * j + 3), &b0, &b1, &b2);
    *S0 = a0 + b0 + Q0; *S1 = a1 + b1; *S2 = a2 + b2 + Q1;
}

__kernel void associate(__global const float *pose_pred, __global const float *pose_cov,
                        __global const float *lm_mean, __global const float *lm_cov, __global const long *lm_id,
                        __global const float *lm_desc, __global int *assoc, __global const float *z,
                        __global const long *ids, __global const float *desc, const int K) {
    const int m = get_global_id(0);
    if (m >= M) return;
#if ASSOC_ML
    for (int k = 0; k < K; ++k) {
        float best = -INFINITY;
        int arg = 0;
        for (int j = 0; j < L; ++j) {
            if (AT(lm_id, j) == FREE) continue;
            bool taken = false;
            for (int q = 0; q < k; ++q) taken = taken || AT(assoc, q) == j;
            if (taken) continue;
#if E
            if (fabs(AT(lm_desc, j) - desc[k]) > DESC_GATE) continue;
#endif
            float zr, zb, S0, S1, S2;
            predicted(pose_pred, pose_cov, lm_mean, lm_cov, m, j, &zr, &zb, &S0, &S1, &S2);
            float ll = loglik2(z[2 * k] - zr, wrap(z[2 * k + 1] - zb), S0, S1, S2);
            if (ll > best) { best = ll; arg = j; }
        }
        AT(assoc, k) = best >= LOG_P0 ? arg : NEW;
    }
#else
    for (int k = 0; k < K; ++k) {
        long id = ids[k];
        int slot = NEW;
        if (id < 0) slot = IGNORED;
        else
            for (int j = 0; j < L; ++j)
                if (AT(lm_id, j) == id) { slot = j; break; }
#if HAS_GATE
        if (slot >= 0) {
            float zr, zb, S0, S1, S2, i00, i01, i11;
            predicted(pose_pred, pose_cov, lm_mean, lm_cov, m, slot, &zr, &zb, &S0, &S1, &S2);
            float n0 = z[2 * k] - zr, n1 = wrap(z[2 * k + 1] - zb);
            inv_sym2(S0, S1, S2, &i00, &i01, &i11);
            if (n0 * n0 * i00 + 2.0f * n0 * n1 * i01 + n1 * n1 * i11 > GATE_CHI2) slot = GATED - slot;
        }
#endif
        AT(assoc, k) = slot;
    }
#endif
}
