// FB2 proposal (slamcore/reference/proposal.py; as plugins/opencl/kernels/proposal.cl) of particle m: its matched
// observations folded into N(pose_pred, pose_cov) in gain form, then a draw with FB2's normals through the
// jittered Cholesky factor of slamcore.reference.linalg.chol3. False (the pose stays) when none matched.

#include "measure.glsl"

bool propose_particle(int m, int K, uint step, uint k0, uint k1, out vec3 ps) {
    float mx = AT(pose_pred, 0), my = AT(pose_pred, 1), mt = AT(pose_pred, 2);
    float P[6] = float[6](AT(pose_cov, 0), AT(pose_cov, 1), AT(pose_cov, 2), AT(pose_cov, 4), AT(pose_cov, 5),
                          AT(pose_cov, 8));
    bool matched = false;
    for (int k = 0; k < K; ++k) {
        int j = AT(assoc, k);
        if (j < 0) continue;
        matched = true;
        Landmark l = load_lm(m, j);
        vec2 zh;
        float Hm[2 * LD], h[6];
        meas_jacobians(mx, my, mt, l, zh, h, Hm);
        vec3 qj = quad_lm(Hm, l.C);
        float q0 = qj.x + Q0, q1 = qj.y, q2 = qj.z + Q1;
        float xx = P[0], xy = P[1], xt = P[2], yy = P[3], yt = P[4], tt = P[5];
        float a0 = xx * h[0] + xy * h[1] + xt * h[2], b0 = xx * h[3] + xy * h[4] + xt * h[5];
        float a1 = xy * h[0] + yy * h[1] + yt * h[2], b1 = xy * h[3] + yy * h[4] + yt * h[5];
        float a2 = xt * h[0] + yt * h[1] + tt * h[2], b2 = xt * h[3] + yt * h[4] + tt * h[5];
        float S0 = h[0] * a0 + h[1] * a1 + h[2] * a2 + q0, S1 = h[0] * b0 + h[1] * b1 + h[2] * b2 + q1;
        float S2 = h[3] * b0 + h[4] * b1 + h[5] * b2 + q2;
        float i00, i01, i11;
        inv_sym2(S0, S1, S2, i00, i01, i11);
        float k00 = a0 * i00 + b0 * i01, k01 = a0 * i01 + b0 * i11;
        float k10 = a1 * i00 + b1 * i01, k11 = a1 * i01 + b1 * i11;
        float k20 = a2 * i00 + b2 * i01, k21 = a2 * i01 + b2 * i11;
        vec2 n = meas_innovation(Z(2 * k), Z(2 * k + 1), zh);
        float n0 = n.x, n1 = n.y;
        mx += k00 * n0 + k01 * n1; my += k10 * n0 + k11 * n1; mt = wrap(mt + k20 * n0 + k21 * n1);
        P[0] = xx - (k00 * a0 + k01 * b0); P[1] = xy - (k00 * a1 + k01 * b1); P[2] = xt - (k00 * a2 + k01 * b2);
        P[3] = yy - (k10 * a1 + k11 * b1); P[4] = yt - (k10 * a2 + k11 * b2); P[5] = tt - (k20 * a2 + k21 * b2);
    }
    if (!matched) return false;
    float d = 1e-6 * (abs(P[0]) + abs(P[3]) + abs(P[5])), fl = 1e-18;
    float l00 = sqrt(max(P[0] + d, fl)), l10 = P[1] / l00, l20 = P[2] / l00;
    float l11 = sqrt(max(P[3] + d - l10 * l10, fl)), l21 = (P[4] - l20 * l10) / l11;
    float l22 = sqrt(max(P[5] + d - l20 * l20 - l21 * l21, fl));
    vec4 e = normals(uint(m), 0u, 2u, step, k0, k1);
    ps = vec3(mx + l00 * e.x, my + l10 * e.x + l11 * e.y, wrap(mt + l20 * e.x + l21 * e.y + l22 * e.z));
    return true;
}
