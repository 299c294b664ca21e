// The measurement model behind one interface, for both APIs: the run's model's branch
// (slamcore.models.MeasurementModel.device_source, e.g. slamcore/models/range_bearing.h and camera.h) is spliced
// at the include of model:measurement and defines the four functions below. A landmark is LD floats of EKF mean,
// an LD x LD covariance (row-major) and LA floats of anchor (the camera's first-view position; none for point
// landmarks). Slot j of particle m holds
// AT(lm_mean, LD * j + i), AT(lm_cov, LD * LD * j + i) and AT(lm_anchor, LA * j + i).
//
//   meas_jacobians(x, y, th, l)        z_hat, H_s = dh/ds (2x3) and H_m = dh/dmu (2xLD), row-major
//   meas_innovation(z0, z1, z_hat)     z - z_hat, with the bearing wrapped (range-bearing)
//   meas_sees(x, y, th, l)             whether the landmark is expected in view from the pose
//   meas_initialize(x, y, th, z0, z1)  FB4: mean, covariance and anchor of a new landmark

#define LA1 (LA > 0 ? LA : 1)
#define LM_PARAMS GPTR(const float, lm_mean) GPTR(const float, lm_cov) GPTR(const float, lm_anchor)
#define LM_ARGS GARG(lm_mean) GARG(lm_cov) GARG(lm_anchor)

DEFSTRUCT(Landmark) { float mu[LD]; float C[LD * LD]; float a[LA1]; };

// a measurement's prediction and Jacobians
DEFSTRUCT(Jacobians) { V2 z; float Hs[6]; float Hm[2 * LD]; };

FN Landmark load_lm(LM_PARAMS int m, int j) {
    Landmark l;
    for (int i = 0; i < LD; ++i) l.mu[i] = AT(lm_mean, LD * j + i);
    for (int i = 0; i < LD * LD; ++i) l.C[i] = AT(lm_cov, LD * LD * j + i);
    for (int i = 0; i < LA1; ++i) l.a[i] = 0.0f;
    for (int i = 0; i < LA; ++i) l.a[i] = AT(lm_anchor, LA * j + i);
    return l;
}

// slot j's mean and anchor, all that meas_sees reads (the covariance is left zero: a scan over the map's slots
// reads LD * LD floats less a slot)
FN Landmark load_lm_point(LM_PARAMS int m, int j) {
    Landmark l;
    for (int i = 0; i < LD; ++i) l.mu[i] = AT(lm_mean, LD * j + i);
    for (int i = 0; i < LD * LD; ++i) l.C[i] = 0.0f;
    for (int i = 0; i < LA1; ++i) l.a[i] = 0.0f;
    for (int i = 0; i < LA; ++i) l.a[i] = AT(lm_anchor, LA * j + i);
    return l;
}

#ifdef LM_WRITABLE
// the mean and covariance (FB3's update; FB4 writes the anchor too)
FN void store_lm(GPTR(float, lm_mean) GPTR(float, lm_cov) int m, int j, Landmark l) {
    for (int i = 0; i < LD; ++i) AT(lm_mean, LD * j + i) = l.mu[i];
    for (int i = 0; i < LD * LD; ++i) AT(lm_cov, LD * LD * j + i) = l.C[i];
}
#endif

// H C H^T (x, y, z: the symmetric 2x2) of H (2 x LD) and C (LD x LD)
FN V3 quad_lm(float H[2 * LD], float C[LD * LD]) {
    V3 o = MAKE3(0.0f, 0.0f, 0.0f);
    for (int i = 0; i < LD; ++i) {
        float t0 = 0.0f, t1 = 0.0f;
        for (int k = 0; k < LD; ++k) { t0 += H[k] * C[k * LD + i]; t1 += H[LD + k] * C[k * LD + i]; }
        o += MAKE3(t0 * H[i], t0 * H[LD + i], t1 * H[LD + i]);
    }
    return o;
}

// the run's measurement model: its meas_jacobians, meas_innovation, meas_sees, meas_initialize
#include "model:measurement"

#define PREDICTED_PARAMS GPTR(const float, pose_pred) GPTR(const float, pose_cov) LM_PARAMS
#define PREDICTED_ARGS GARG(pose_pred) GARG(pose_cov) LM_ARGS
