// Data association (slamcore.blocks.associate; reference slamcore/reference/associate.py): one work-item per
// particle. Known ids: the slot holding each id (the host has marked repeated and negative ids -1: ignored),
// outliers beyond GATE_CHI2 marked GATED - slot. Maximum likelihood: each observation in turn takes the most likely
// occupied slot not taken by an earlier one, if its log-likelihood is at least LOG_P0, else starts a new landmark.

// the predicted observation of slot j at the predicted pose and its covariance H_s R H_s^T + H_m Sigma_j H_m^T + Q
inline void predicted(__global const float *pose_pred, __global const float *pose_cov,
                      __global const float *lm_mean, __global const float *lm_cov, __global const float *lm_anchor,
                      int m, int j, float *zh, float *S) {
    landmark l = load_lm(lm_mean, lm_cov, lm_anchor, m, j);
    float Hm[2 * LD], Hs[6], R[6], a[3];
    meas_jacobians(AT(pose_pred, 0), AT(pose_pred, 1), AT(pose_pred, 2), &l, zh, Hs, Hm);
    load_cov3(pose_cov, m, R);
    quad23(Hs, R, &a[0], &a[1], &a[2]);
    quad_lm(Hm, l.C, S);
    S[0] += a[0] + Q0; S[1] += a[1]; S[2] += a[2] + Q1;
}

__kernel void associate(__global const float *pose_pred, __global const float *pose_cov,
                        __global const float *lm_mean, __global const float *lm_cov,
                        __global const float *lm_anchor, __global const long *lm_id, __global const float *lm_desc,
                        __global int *assoc, __global const float *z,
                        __global const long *ids, __global const float *desc, const int K) {
    const int m = get_global_id(0);
    if (m >= M) return;
#if ASSOC_ML
    uint taken[(L + 31) / 32];  // slots matched by earlier observations, one bit each
    for (int i = 0; i < (L + 31) / 32; ++i) taken[i] = 0u;
    for (int k = 0; k < K; ++k) {
        float best = -INFINITY;
        int arg = 0;
        for (int j = 0; j < L; ++j) {
            if (AT(lm_id, j) == FREE || (taken[j >> 5] >> (j & 31)) & 1u) continue;
#if E
            if (fabs(AT(lm_desc, j) - desc[k]) > DESC_GATE) continue;
#endif
            float zh[2], S[3], n[2];
            predicted(pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, m, j, zh, S);
            meas_innovation(z[2 * k], z[2 * k + 1], zh, n);
            float ll = loglik2(n[0], n[1], S[0], S[1], S[2]);
            if (ll > best) { best = ll; arg = j; }
        }
        bool match = best >= LOG_P0;
        if (match) taken[arg >> 5] |= 1u << (arg & 31);
        AT(assoc, k) = match ? arg : NEW;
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
            float zh[2], S[3], n[2], i00, i01, i11;
            predicted(pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, m, slot, zh, S);
            meas_innovation(z[2 * k], z[2 * k + 1], zh, n);
            inv_sym2(S[0], S[1], S[2], &i00, &i01, &i11);
            if (n[0] * n[0] * i00 + 2.0f * n[0] * n[1] * i01 + n[1] * n[1] * i11 > GATE_CHI2) slot = GATED - slot;
        }
#endif
        AT(assoc, k) = slot;
    }
#endif
}
