// The predicted observation of slot j at particle m's predicted pose and its covariance
// S = H_s R H_s^T + H_m Sigma_j H_m^T + Q (x, y, z: the symmetric 2x2); for shaders that declare pose_pred,
// pose_cov, lm_mean, lm_cov and lm_anchor.

#include "measure.glsl"

vec3 predicted(int m, int j, out vec2 zh) {
    Landmark l = load_lm(m, j);
    float Hm[2 * LD], Hs[6], a0, a1, a2;
    meas_jacobians(AT(pose_pred, 0), AT(pose_pred, 1), AT(pose_pred, 2), l, zh, Hs, Hm);
    float R[6] = float[6](AT(pose_cov, 0), AT(pose_cov, 1), AT(pose_cov, 2), AT(pose_cov, 4), AT(pose_cov, 5),
                          AT(pose_cov, 8));
    quad23(Hs, R, a0, a1, a2);
    return quad_lm(Hm, l.C) + vec3(a0 + Q0, a1, a2 + Q1);
}
