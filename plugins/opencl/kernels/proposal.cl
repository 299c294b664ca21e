// FB2 proposal (slamcore.blocks.proposal; reference slamcore/reference/proposal.py): one work-item per particle.
// The matched observations are folded one at a time into N(pose_pred, pose_cov) in gain form, then the pose is
// drawn from it with FB2's normals (counter (m, 0, 2, step)) through a jittered Cholesky factor. A particle with
// no match keeps FB1's sample.

__kernel void fb2_proposal(__global float *pose, __global const float *pose_pred, __global const float *pose_cov,
                           __global const float *lm_mean, __global const float *lm_cov,
                           __global const float *lm_anchor, __global const int *assoc,
                           __global const float *z, const int K, const uint step, const uint k0, const uint k1) {
    const int m = get_global_id(0);
    if (m >= M) return;
    float mx = AT(pose_pred, 0), my = AT(pose_pred, 1), mt = AT(pose_pred, 2);
    float P[6];
    load_cov3(pose_cov, m, P);
    bool matched = false;
    for (int k = 0; k < K; ++k) {
        int j = AT(assoc, k);
        if (j < 0) continue;
        matched = true;
        landmark l = load_lm(lm_mean, lm_cov, lm_anchor, m, j);
        float zh[2], Hm[2 * LD], h[6], qj[3], n[2];
        meas_jacobians(mx, my, mt, &l, zh, h, Hm);
        quad_lm(Hm, l.C, qj);
        float q0 = qj[0] + Q0, q1 = qj[1], q2 = qj[2] + Q1;
        float xx = P[0], xy = P[1], xt = P[2], yy = P[3], yt = P[4], tt = P[5];
        float a0 = xx * h[0] + xy * h[1] + xt * h[2], b0 = xx * h[3] + xy * h[4] + xt * h[5];
        float a1 = xy * h[0] + yy * h[1] + yt * h[2], b1 = xy * h[3] + yy * h[4] + yt * h[5];
        float a2 = xt * h[0] + yt * h[1] + tt * h[2], b2 = xt * h[3] + yt * h[4] + tt * h[5];
        float S0 = h[0] * a0 + h[1] * a1 + h[2] * a2 + q0, S1 = h[0] * b0 + h[1] * b1 + h[2] * b2 + q1;
        float S2 = h[3] * b0 + h[4] * b1 + h[5] * b2 + q2;
        float i00, i01, i11;
        inv_sym2(S0, S1, S2, &i00, &i01, &i11);
        float k00 = a0 * i00 + b0 * i01, k01 = a0 * i01 + b0 * i11;
        float k10 = a1 * i00 + b1 * i01, k11 = a1 * i01 + b1 * i11;
        float k20 = a2 * i00 + b2 * i01, k21 = a2 * i01 + b2 * i11;
        meas_innovation(z[2 * k], z[2 * k + 1], zh, n);
        mx += k00 * n[0] + k01 * n[1]; my += k10 * n[0] + k11 * n[1]; mt = wrap(mt + k20 * n[0] + k21 * n[1]);
        P[0] = xx - (k00 * a0 + k01 * b0); P[1] = xy - (k00 * a1 + k01 * b1); P[2] = xt - (k00 * a2 + k01 * b2);
        P[3] = yy - (k10 * a1 + k11 * b1); P[4] = yt - (k10 * a2 + k11 * b2); P[5] = tt - (k20 * a2 + k21 * b2);
    }
    if (!matched) return;
    // Cholesky factor of P + 1e-6 trace(P) I, as slamcore.reference.linalg.chol3: the jitter keeps a singular
    // covariance's null pivot (rounding, in float32 up to 1e-7 of the trace) from dividing noise into the draw
    const float d = 1e-6f * (fabs(P[0]) + fabs(P[3]) + fabs(P[5])), floor_ = 1e-18f;
    float l00 = sqrt(fmax(P[0] + d, floor_)), l10 = P[1] / l00, l20 = P[2] / l00;
    float l11 = sqrt(fmax(P[3] + d - l10 * l10, floor_)), l21 = (P[4] - l20 * l10) / l11;
    float l22 = sqrt(fmax(P[5] + d - l20 * l20 - l21 * l21, floor_));
    float4 e = normals((uint)m, 0u, 2u, step, k0, k1);
    AT(pose, 0) = mx + l00 * e.x;
    AT(pose, 1) = my + l10 * e.x + l11 * e.y;
    AT(pose, 2) = wrap(mt + l20 * e.x + l21 * e.y + l22 * e.z);
}
