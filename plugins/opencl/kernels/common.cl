// Shared by every slamcore OpenCL kernel: the core's shared prelude and Philox (slamcore/device/), the layout of
// fields.
//
// Layout: a field of host shape (M, r...) lives on the device as (r..., M): element (m, r) at r * M + m, so the
// work-items of a work-group (consecutive particles) read consecutive addresses. AT(a, r) is particle m's entry r.
// Build-time constants (-D): M particles, L map slots, E descriptor components, the model constants of
// slamcore's FilterSpec and the slot sentinels FREE, NEW, IGNORED, GATED (slamcore.device.model_constants).

#define AT(a, r) (a)[(r) * M + m]
#include "device:prelude.cl.h"
#include "device:philox.h"
#define LOG_2PI_SQ 3.67575413281869f  // 2 log(2 pi)

// symmetric 2x2 (a, b; b, d): inverse components and determinant
inline float inv_sym2(float a, float b, float d, float *i00, float *i01, float *i11) {
    float det = a * d - b * b, inv = 1.0f / det;
    *i00 = d * inv; *i01 = -b * inv; *i11 = a * inv;
    return det;
}

inline float loglik2(float n0, float n1, float a, float b, float d) {
    float i00, i01, i11;
    float det = inv_sym2(a, b, d, &i00, &i01, &i11);
    return -0.5f * (n0 * n0 * i00 + 2.0f * n0 * n1 * i01 + n1 * n1 * i11) - 0.5f * (LOG_2PI_SQ + log(det));
}

// The range-bearing model (slamcore.models.range_bearing.RangeBearing.terms): prediction of landmark (lx, ly)
// from pose (x, y, th) with the sensor at offset (OX, OY, YAW), H_m row-major (m00, m01, m10, m11) and
// H_s row-major (s0..s5).
inline void rb_terms(float x, float y, float th, float lx, float ly, float *zr, float *zb, float *Hm, float *Hs) {
    float c = cos(th), s = sin(th);
    float dpx = -OX * s - OY * c, dpy = OX * c - OY * s;
    float dx = lx - (x + OX * c - OY * s), dy = ly - (y + OX * s + OY * c);
    float q = fmax(dx * dx + dy * dy, 1e-18f), r = sqrt(q);
    Hm[0] = dx / r; Hm[1] = dy / r; Hm[2] = -dy / q; Hm[3] = dx / q;
    *zr = r;
    *zb = wrap(atan2(dy, dx) - th - YAW);
    Hs[0] = -Hm[0]; Hs[1] = -Hm[1]; Hs[2] = -(Hm[0] * dpx + Hm[1] * dpy);
    Hs[3] = -Hm[2]; Hs[4] = -Hm[3]; Hs[5] = -(Hm[2] * dpx + Hm[3] * dpy) - 1.0f;
}

// H R H^T for a 2x3 H and symmetric 3x3 R = (xx, xy, xt, yy, yt, tt)
inline void quad23(const float *H, const float *R, float *o0, float *o1, float *o2) {
    float u0 = H[0] * R[0] + H[1] * R[1] + H[2] * R[2], u1 = H[0] * R[1] + H[1] * R[3] + H[2] * R[4];
    float u2 = H[0] * R[2] + H[1] * R[4] + H[2] * R[5];
    float v0 = H[3] * R[0] + H[4] * R[1] + H[5] * R[2], v1 = H[3] * R[1] + H[4] * R[3] + H[5] * R[4];
    float v2 = H[3] * R[2] + H[4] * R[4] + H[5] * R[5];
    *o0 = u0 * H[0] + u1 * H[1] + u2 * H[2]; *o1 = u0 * H[3] + u1 * H[4] + u2 * H[5];
    *o2 = v0 * H[3] + v1 * H[4] + v2 * H[5];
}

// the symmetric 3x3 pose covariance of particle m (x, y, theta order)
inline void load_cov3(__global const float *cov, int m, float *R) {
    R[0] = AT(cov, 0); R[1] = AT(cov, 1); R[2] = AT(cov, 2); R[3] = AT(cov, 4); R[4] = AT(cov, 5); R[5] = AT(cov, 8);
}

// whether landmark (lx, ly) lies in the sensor's range and field of view from pose (x, y, th)
inline bool rb_visible(float x, float y, float th, float lx, float ly) {
    float c = cos(th), s = sin(th);
    float dx = lx - (x + OX * c - OY * s), dy = ly - (y + OX * s + OY * c);
    float q = dx * dx + dy * dy;
    bool ok = q <= MAX_RANGE2 && q >= MIN_RANGE2;
#if LIMITED_FOV
    ok = ok && (dx * cos(th + YAW) + dy * sin(th + YAW) >= COS_HALF_FOV * sqrt(q));
#endif
    return ok;
}

// The generator's raw words for given counters (the tests compare them with slamcore.rng for many counters).
__kernel void rng_words(__global const uint4 *counters, __global uint4 *out, const uint k0, const uint k1,
                        const int n) {
    int i = get_global_id(0);
    if (i < n) out[i] = philox(counters[i], k0, k1);
}
