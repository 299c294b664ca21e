// FB2 proposal of particle m (slamcore/reference/proposal.py), for both APIs: its matched observations folded one
// at a time into N(pose_pred, pose_cov) in gain form (under WEIGHTS_JOINT each adding its predictive log-density
// under the Gaussian folded so far to `log_lik`: the step's importance weight, in sequence), then a draw with
// FB2's normals (counter (m, 0, 2, step)) through the jittered Cholesky factor of slamcore.reference.linalg.chol3.
// `matched` false: the pose stays (FB1's sample) and log_lik is 0.

DEFSTRUCT(Proposed) { bool matched; V3 drawn; float log_lik; };

FN Proposed propose_particle(PREDICTED_PARAMS GPTR(const int, assoc) GPTR(const float, z) int m, int K, uint step,
                             uint k0, uint k1) {
    Proposed o;
    float mx = AT(pose_pred, 0), my = AT(pose_pred, 1), mt = AT(pose_pred, 2);
    float P[6];
    P[0] = AT(pose_cov, 0); P[1] = AT(pose_cov, 1); P[2] = AT(pose_cov, 2);
    P[3] = AT(pose_cov, 4); P[4] = AT(pose_cov, 5); P[5] = AT(pose_cov, 8);
    o.matched = false;
    o.drawn = MAKE3(0.0f, 0.0f, 0.0f);
    o.log_lik = 0.0f;
    for (int k = 0; k < K; ++k) {
        int j = AT(assoc, k);
        if (j < 0) continue;
        o.matched = true;
        Landmark l = load_lm(LM_ARGS m, j);
        Jacobians J = meas_jacobians(mx, my, mt, l);
        V3 qj = quad_lm(J.Hm, l.C);
        float q0 = qj.x + Q0, q1 = qj.y, q2 = qj.z + Q1;
        float xx = P[0], xy = P[1], xt = P[2], yy = P[3], yt = P[4], tt = P[5];
        float a0 = xx * J.Hs[0] + xy * J.Hs[1] + xt * J.Hs[2], b0 = xx * J.Hs[3] + xy * J.Hs[4] + xt * J.Hs[5];
        float a1 = xy * J.Hs[0] + yy * J.Hs[1] + yt * J.Hs[2], b1 = xy * J.Hs[3] + yy * J.Hs[4] + yt * J.Hs[5];
        float a2 = xt * J.Hs[0] + yt * J.Hs[1] + tt * J.Hs[2], b2 = xt * J.Hs[3] + yt * J.Hs[4] + tt * J.Hs[5];
        float S0 = J.Hs[0] * a0 + J.Hs[1] * a1 + J.Hs[2] * a2 + q0;
        float S1 = J.Hs[0] * b0 + J.Hs[1] * b1 + J.Hs[2] * b2 + q1;
        float S2 = J.Hs[3] * b0 + J.Hs[4] * b1 + J.Hs[5] * b2 + q2;
        Inv2 s = inv_sym2(S0, S1, S2);
        V2 n = meas_innovation(Z(2 * k), Z(2 * k + 1), J.z);
#if WEIGHTS_JOINT
        o.log_lik += loglik2(n.x, n.y, S0, S1, S2);
#endif
        float k00 = a0 * s.i00 + b0 * s.i01, k01 = a0 * s.i01 + b0 * s.i11;
        float k10 = a1 * s.i00 + b1 * s.i01, k11 = a1 * s.i01 + b1 * s.i11;
        float k20 = a2 * s.i00 + b2 * s.i01, k21 = a2 * s.i01 + b2 * s.i11;
        mx += k00 * n.x + k01 * n.y; my += k10 * n.x + k11 * n.y; mt = wrap(mt + k20 * n.x + k21 * n.y);
        P[0] = xx - (k00 * a0 + k01 * b0); P[1] = xy - (k00 * a1 + k01 * b1); P[2] = xt - (k00 * a2 + k01 * b2);
        P[3] = yy - (k10 * a1 + k11 * b1); P[4] = yt - (k10 * a2 + k11 * b2); P[5] = tt - (k20 * a2 + k21 * b2);
    }
    if (!o.matched) return o;
    // Cholesky factor of P + 1e-6 trace(P) I, as slamcore.reference.linalg.chol3: the jitter keeps a singular
    // covariance's null pivot (rounding, in float32 up to 1e-7 of the trace) from dividing noise into the draw
    float d = 1e-6f * (FABS(P[0]) + FABS(P[3]) + FABS(P[5])), fl = 1e-18f;
    float l00 = sqrt(max(P[0] + d, fl)), l10 = P[1] / l00, l20 = P[2] / l00;
    float l11 = sqrt(max(P[3] + d - l10 * l10, fl)), l21 = (P[4] - l20 * l10) / l11;
    float l22 = sqrt(max(P[5] + d - l20 * l20 - l21 * l21, fl));
    V4 e = normals(U32(m), 0u, 2u, step, k0, k1);
    o.drawn = MAKE3(mx + l00 * e.x, my + l10 * e.x + l11 * e.y, wrap(mt + l20 * e.x + l21 * e.y + l22 * e.z));
    return o;
}
