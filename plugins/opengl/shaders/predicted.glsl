// The predicted observation of slot j at particle m's predicted pose and its covariance
// H_s R H_s^T + H_m Sigma_j H_m^T + Q; for shaders that declare pose_pred, pose_cov, lm_mean and lm_cov.

void predicted(int m, int j, out float zr, out float zb, out float S0, out float S1, out float S2) {
    float Hm[4], Hs[6], a0, a1, a2, b0, b1, b2;
    rb_terms(AT(pose_pred, 0), AT(pose_pred, 1), AT(pose_pred, 2), AT(lm_mean, 2 * j), AT(lm_mean, 2 * j + 1),
             zr, zb, Hm, Hs);
    float R[6] = float[6](AT(pose_cov, 0), AT(pose_cov, 1), AT(pose_cov, 2), AT(pose_cov, 4), AT(pose_cov, 5),
                          AT(pose_cov, 8));
    quad23(Hs, R, a0, a1, a2);
    quad2(Hm, AT(lm_cov, 4 * j), AT(lm_cov, 4 * j + 1), AT(lm_cov, 4 * j + 3), b0, b1, b2);
    S0 = a0 + b0 + Q0; S1 = a1 + b1; S2 = a2 + b2 + Q1;
}
