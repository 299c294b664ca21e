// FB3 estimation (slamcore/reference/estimate.py; as plugins/opencl/kernels/estimate.cl): an observation's
// log-likelihood at the predicted pose, the landmark's Joseph-form update at the sampled pose, and the existence
// counter's rule.

#include "predicted.glsl"

// the log-weight term of particle m's observation k with association a: 0 for a new or an ignored one, the gate's
// penalty for an outlier
float obs_log_weight(int m, int k, int a) {
    if (a == NEW || a == IGNORED) return 0.0;
    bool gated = a <= GATED;
    int j = gated ? GATED - a : a;
    vec2 zh;
    vec3 S = predicted(m, j, zh);
    if (gated) {
        float i00, i01, i11;
        float det = inv_sym2(S.x, S.y, S.z, i00, i01, i11);
        return -0.5 * GATE_CHI2 - 0.5 * (LOG_2PI_SQ + log(det));
    }
    vec2 n = meas_innovation(Z(2 * k), Z(2 * k + 1), zh);
    return loglik2(n.x, n.y, S.x, S.y, S.z);
}

// the landmark's EKF update at the sampled pose, in Joseph form (as ekf_update in estimate.cl):
// S = H_m C H_m^T + Q, G = C H_m^T S^-1, mu += G nu, C = (I - G H_m) C (I - G H_m)^T + G Q G^T
Landmark ekf_update(float x, float y, float th, Landmark l, float z0, float z1) {
    vec2 zh;
    float Hs[6], Hm[2 * LD], T[2 * LD], G[2 * LD], A[LD * LD], AC[LD * LD];
    meas_jacobians(x, y, th, l, zh, Hs, Hm);
    vec2 n = meas_innovation(z0, z1, zh);
    for (int i = 0; i < LD; ++i) {
        T[2 * i] = 0.0; T[2 * i + 1] = 0.0;
        for (int k = 0; k < LD; ++k) {
            T[2 * i] += l.C[i * LD + k] * Hm[k];
            T[2 * i + 1] += l.C[i * LD + k] * Hm[LD + k];
        }
    }
    float s0 = Q0, s1 = 0.0, s2 = Q1, i00, i01, i11;
    for (int i = 0; i < LD; ++i) {
        s0 += Hm[i] * T[2 * i]; s1 += Hm[i] * T[2 * i + 1]; s2 += Hm[LD + i] * T[2 * i + 1];
    }
    inv_sym2(s0, s1, s2, i00, i01, i11);
    for (int i = 0; i < LD; ++i) {
        G[2 * i] = T[2 * i] * i00 + T[2 * i + 1] * i01;
        G[2 * i + 1] = T[2 * i] * i01 + T[2 * i + 1] * i11;
    }
    for (int i = 0; i < LD; ++i)
        for (int k = 0; k < LD; ++k)
            A[i * LD + k] = (i == k ? 1.0 : 0.0) - G[2 * i] * Hm[k] - G[2 * i + 1] * Hm[LD + k];
    for (int i = 0; i < LD; ++i)
        for (int k = 0; k < LD; ++k) {
            AC[i * LD + k] = 0.0;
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
int settle_exist(int e, bool hit, bool seen, bool sees) {
    if (hit) return e + 1;
    if (seen) return e;
    return sees ? e - EXIST_MISS : e;
}
