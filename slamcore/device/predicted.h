// What the filter expects of a landmark, for both APIs (after measure.h).

// the predicted observation of slot j at particle m's predicted pose and its covariance
// S = H_s R H_s^T + H_m Sigma_j H_m^T + Q (x, y, z: the symmetric 2x2)
DEFSTRUCT(Predicted2) { V2 z; V3 S; };

FN Predicted2 predicted(PREDICTED_PARAMS int m, int j) {
    Predicted2 o;
    Landmark l = load_lm(LM_ARGS m, j);
    Jacobians J = meas_jacobians(AT(pose_pred, 0), AT(pose_pred, 1), AT(pose_pred, 2), l);
    float R[6];
    R[0] = AT(pose_cov, 0); R[1] = AT(pose_cov, 1); R[2] = AT(pose_cov, 2);
    R[3] = AT(pose_cov, 4); R[4] = AT(pose_cov, 5); R[5] = AT(pose_cov, 8);
    V3 a = quad23(J.Hs, R);
    o.z = J.z;
    o.S = quad_lm(J.Hm, l.C) + MAKE3(a.x + Q0, a.y, a.z + Q1);
    return o;
}
