// FB3 estimation (slamcore.blocks.estimate; reference slamcore/reference/estimate.py): one work-item per
// particle. Each matched observation adds its log-likelihood at the predicted pose (an outlier the gate rejected
// adds that of an observation on the gate) and updates its landmark at the sampled pose in Joseph form; under
// maximum likelihood each new landmark adds LOG_P0; then existence counting: +1 when hit, -EXIST_MISS when in
// view and neither hit nor gated out; below zero the slot is freed. counters[0] += slots freed.

// Landmark j's EKF update at the sampled pose with observation (z0, z1), in Joseph form:
// S = H_m C H_m^T + Q, G = C H_m^T S^-1, mu += G nu, C = (I - G H_m) C (I - G H_m)^T + G Q G^T
inline void ekf_update(float x, float y, float th, landmark *l, float z0, float z1) {
    float zh[2], Hs[6], Hm[2 * LD], n[2], T[2 * LD], G[2 * LD], A[LD * LD], AC[LD * LD];
    meas_jacobians(x, y, th, l, zh, Hs, Hm);
    meas_innovation(z0, z1, zh, n);
    for (int i = 0; i < LD; ++i) {  // T = C H_m^T (LD x 2)
        T[2 * i] = 0.0f; T[2 * i + 1] = 0.0f;
        for (int k = 0; k < LD; ++k) {
            T[2 * i] += l->C[i * LD + k] * Hm[k];
            T[2 * i + 1] += l->C[i * LD + k] * Hm[LD + k];
        }
    }
    float s0 = Q0, s1 = 0.0f, s2 = Q1, i00, i01, i11;
    for (int i = 0; i < LD; ++i) {
        s0 += Hm[i] * T[2 * i]; s1 += Hm[i] * T[2 * i + 1]; s2 += Hm[LD + i] * T[2 * i + 1];
    }
    inv_sym2(s0, s1, s2, &i00, &i01, &i11);
    for (int i = 0; i < LD; ++i) {
        G[2 * i] = T[2 * i] * i00 + T[2 * i + 1] * i01;
        G[2 * i + 1] = T[2 * i] * i01 + T[2 * i + 1] * i11;
    }
    for (int i = 0; i < LD; ++i)
        for (int k = 0; k < LD; ++k)
            A[i * LD + k] = (i == k ? 1.0f : 0.0f) - G[2 * i] * Hm[k] - G[2 * i + 1] * Hm[LD + k];
    for (int i = 0; i < LD; ++i)
        for (int k = 0; k < LD; ++k) {
            AC[i * LD + k] = 0.0f;
            for (int q = 0; q < LD; ++q) AC[i * LD + k] += A[i * LD + q] * l->C[q * LD + k];
        }
    for (int i = 0; i < LD; ++i) {
        l->mu[i] += G[2 * i] * n[0] + G[2 * i + 1] * n[1];
        for (int k = i; k < LD; ++k) {
            float v = G[2 * i] * G[2 * k] * Q0 + G[2 * i + 1] * G[2 * k + 1] * Q1;
            for (int q = 0; q < LD; ++q) v += AC[i * LD + q] * A[k * LD + q];
            l->C[i * LD + k] = v;
            l->C[k * LD + i] = v;
        }
    }
}

#define HIT (1 << 30)
#define SEEN (1 << 29)

__kernel void fb3_estimate(__global const float *pose, __global const float *pose_pred,
                           __global const float *pose_cov, __global float *lm_mean, __global float *lm_cov,
                           __global const float *lm_anchor, __global long *lm_id, __global int *lm_exist,
                           __global int *lm_count, __global const int *assoc, __global float *log_weight,
                           __global const float *z, const int K, __global int *counters) {
    const int m = get_global_id(0);
    if (m >= M) return;
    const float x = AT(pose, 0), y = AT(pose, 1), th = AT(pose, 2);
    float lw = 0.0f;
    int fresh = 0;
    for (int k = 0; k < K; ++k) {
        int a = AT(assoc, k);
        if (a == NEW) { fresh += 1; continue; }
        if (a == IGNORED) continue;
        bool gated = a <= GATED;
        int j = gated ? GATED - a : a;
        float zh[2], S[3], n[2];
        predicted(pose_pred, pose_cov, lm_mean, lm_cov, lm_anchor, m, j, zh, S);
        if (gated) {
            float i00, i01, i11;
            float det = inv_sym2(S[0], S[1], S[2], &i00, &i01, &i11);
            lw += -0.5f * GATE_CHI2 - 0.5f * (LOG_2PI_SQ + log(det));
            continue;
        }
        meas_innovation(z[2 * k], z[2 * k + 1], zh, n);
        lw += loglik2(n[0], n[1], S[0], S[1], S[2]);
        landmark l = load_lm(lm_mean, lm_cov, lm_anchor, m, j);
        ekf_update(x, y, th, &l, z[2 * k], z[2 * k + 1]);
        store_lm(lm_mean, lm_cov, m, j, &l);
    }
#if ASSOC_ML
    lw += fresh * LOG_P0;
#endif
    AT(log_weight, 0) += lw;
    // existence in O(K + L): the hit and the gated slots are marked in their counters first (HIT, SEEN added;
    // counters stay below SEEN), then every occupied slot is settled once
    for (int k = 0; k < K; ++k) {
        int a = AT(assoc, k);
        if (a >= 0) AT(lm_exist, a) += HIT + 1;
        else if (a <= GATED) AT(lm_exist, GATED - a) += SEEN;
    }
    int removed = 0, occupied = 0;
    for (int j = 0; j < L; ++j) {
        if (AT(lm_id, j) == FREE) continue;
        int e = AT(lm_exist, j);
        if (e >= HIT) e -= HIT;
        else if (e >= SEEN) e -= SEEN;
        else {
            landmark l;
            for (int i = 0; i < LD; ++i) l.mu[i] = AT(lm_mean, LD * j + i);
            for (int i = 0; i < LA; ++i) l.a[i] = AT(lm_anchor, LA * j + i);
            if (meas_sees(x, y, th, &l)) e -= EXIST_MISS;
        }
        if (e < 0) { AT(lm_id, j) = FREE; e = 0; removed += 1; }
        else occupied += 1;
        AT(lm_exist, j) = e;
    }
    if (removed) {
        AT(lm_count, 0) = occupied;
        atomic_add(&counters[0], removed);
    }
}
