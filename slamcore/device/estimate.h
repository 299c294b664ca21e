// FB3 estimation of particle m (slamcore/reference/estimate.py), for both APIs. Each matched observation updates
// its landmark at the sampled pose in Joseph form and, unless FB2 weighed it (WEIGHTS_JOINT), adds its
// log-likelihood at the predicted pose; an outlier the gate rejected adds that of an observation on the gate;
// under maximum likelihood each new landmark adds LOG_P0; then existence counting: +1 when hit, -EXIST_MISS
// when in view and neither hit nor gated out; below zero the slot is freed.

#include "device:predicted.h"

// FB3's log-weight term of particle m's observation k with association a: the gate's penalty for an outlier;
// for a match its log-likelihood at the predicted pose, or 0 under WEIGHTS_JOINT (FB2 weighed it); 0 for a new
// (the caller adds LOG_P0) or an ignored one
FN float obs_log_weight(PREDICTED_PARAMS GPTR(const float, z) int m, int k, int a) {
    if (a == NEW || a == IGNORED) return 0.0f;
    bool gated = a <= GATED;
#if WEIGHTS_JOINT
    if (!gated) return 0.0f;
#endif
    Predicted2 p = predicted(PREDICTED_ARGS m, gated ? GATED - a : a);
    if (gated) return -0.5f * GATE_CHI2 - 0.5f * (LOG_2PI_SQ + log(inv_sym2(p.S.x, p.S.y, p.S.z).det));
    V2 n = meas_innovation(Z(2 * k), Z(2 * k + 1), p.z);
    return loglik2(n.x, n.y, p.S.x, p.S.y, p.S.z);
}

// landmark l's EKF update at the sampled pose with observation (z0, z1), in Joseph form:
// S = H_m C H_m^T + Q, G = C H_m^T S^-1, mu += G nu, C = (I - G H_m) C (I - G H_m)^T + G Q G^T
FN Landmark ekf_update(float x, float y, float th, Landmark l, float z0, float z1) {
    float T[2 * LD], G[2 * LD], A[LD * LD], AC[LD * LD];
    Jacobians J = meas_jacobians(x, y, th, l);
    V2 n = meas_innovation(z0, z1, J.z);
    for (int i = 0; i < LD; ++i) {  // T = C H_m^T (LD x 2)
        T[2 * i] = 0.0f; T[2 * i + 1] = 0.0f;
        for (int k = 0; k < LD; ++k) {
            T[2 * i] += l.C[i * LD + k] * J.Hm[k];
            T[2 * i + 1] += l.C[i * LD + k] * J.Hm[LD + k];
        }
    }
    float s0 = Q0, s1 = 0.0f, s2 = Q1;
    for (int i = 0; i < LD; ++i) {
        s0 += J.Hm[i] * T[2 * i]; s1 += J.Hm[i] * T[2 * i + 1]; s2 += J.Hm[LD + i] * T[2 * i + 1];
    }
    Inv2 s = inv_sym2(s0, s1, s2);
    for (int i = 0; i < LD; ++i) {
        G[2 * i] = T[2 * i] * s.i00 + T[2 * i + 1] * s.i01;
        G[2 * i + 1] = T[2 * i] * s.i01 + T[2 * i + 1] * s.i11;
    }
    for (int i = 0; i < LD; ++i)
        for (int k = 0; k < LD; ++k)
            A[i * LD + k] = (i == k ? 1.0f : 0.0f) - G[2 * i] * J.Hm[k] - G[2 * i + 1] * J.Hm[LD + k];
    for (int i = 0; i < LD; ++i)
        for (int k = 0; k < LD; ++k) {
            AC[i * LD + k] = 0.0f;
            for (int q = 0; q < LD; ++q) AC[i * LD + k] += A[i * LD + q] * l.C[q * LD + k];
        }
    for (int i = 0; i < LD; ++i) {
        l.mu[i] += G[2 * i] * n.x + G[2 * i + 1] * n.y;
        for (int k = i; k < LD; ++k) {
            float v = G[2 * i] * G[2 * k] * Q0 + G[2 * i + 1] * G[2 * k + 1] * Q1;
            for (int q = 0; q < LD; ++q) v += AC[i * LD + q] * A[k * LD + q];
            l.C[i * LD + k] = v;
            l.C[k * LD + i] = v;
        }
    }
    return l;
}

// an occupied slot's counter after the step: +1 when hit, kept when gated, -EXIST_MISS when expected in view and
// missed; below 0 the slot is freed
FN int settle_exist(int e, bool hit, bool seen, bool sees) {
    if (hit) return e + 1;
    if (seen) return e;
    return sees ? e - EXIST_MISS : e;
}

#ifdef LM_WRITABLE
#define HIT (1 << 30)
#define SEEN (1 << 29)

// observations [k_begin, k_end) of particle m, and once k_end is K the existence counters in O(K + L): the hit
// and the gated slots are marked in their counters first (HIT, SEEN added; counters stay below SEEN), then every
// occupied slot is settled once; counters[0] += the slots freed
FN void estimate_particle(GPTR(const float, pose) GPTR(const float, pose_pred) GPTR(const float, pose_cov)
                          GPTR(float, lm_mean) GPTR(float, lm_cov) GPTR(const float, lm_anchor) GPTR(ID_T, lm_id)
                          GPTR(int, lm_exist) GPTR(int, lm_count) GPTR(const int, assoc) GPTR(float, log_weight)
                          GPTR(const float, z) GPTR(int, counters) int m, int K, int k_begin, int k_end) {
    float x = AT(pose, 0), y = AT(pose, 1), th = AT(pose, 2);
    float lw = 0.0f;
    int fresh = 0;
    for (int k = k_begin; k < k_end; ++k) {
        int a = AT(assoc, k);
        fresh += a == NEW ? 1 : 0;
        lw += obs_log_weight(PREDICTED_ARGS GARG(z) m, k, a);
        if (a >= 0) {
            Landmark l = ekf_update(x, y, th, load_lm(LM_ARGS m, a), Z(2 * k), Z(2 * k + 1));
            store_lm(GARG(lm_mean) GARG(lm_cov) m, a, l);
        }
    }
#if ASSOC_ML
    lw += F32(fresh) * LOG_P0;
#endif
    AT(log_weight, 0) += lw;
    if (k_end < K) return;
    for (int k = 0; k < K; ++k) {
        int a = AT(assoc, k);
        if (a >= 0) AT(lm_exist, a) += HIT + 1;
        else if (a <= GATED) AT(lm_exist, GATED - a) += SEEN;
    }
    int removed = 0, occupied = 0;
    for (int j = 0; j < L; ++j) {
        if (AT(lm_id, j) == FREE) continue;
        int e = AT(lm_exist, j);
        bool hit = e >= HIT, seen = !hit && e >= SEEN;
        e -= hit ? HIT + 1 : seen ? SEEN : 0;
        e = settle_exist(e, hit, seen, !hit && !seen && meas_sees(x, y, th, load_lm_point(LM_ARGS m, j)));
        if (e < 0) { AT(lm_id, j) = FREE; e = 0; removed += 1; }
        else occupied += 1;
        AT(lm_exist, j) = e;
    }
    if (removed > 0) {
        AT(lm_count, 0) = occupied;
        ATOMIC_ADD(counters, 0, removed);
    }
}
#endif
