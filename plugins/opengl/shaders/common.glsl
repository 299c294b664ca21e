// Shared by every slamcore shader of both modes (prepended after #version and the run's #defines): the core's
// shared prelude and Philox (slamcore/device/), constants and the small linear algebra of the measurement models. Field reads go
// through AT(field, r), particle m's entry r of a field, which each mode defines (compute/header.glsl: storage
// buffers; fragment/header.glsl: textures); the step's inputs through Z(i), IDS(i) and DESC(i).
// Constants (#define): M, L, the models' parameters, the slot sentinels FREE, NEW, IGNORED, GATED
// (slamcore.device.model_constants).

#include "device:prelude.glsl.h"
#include "device:philox.h"

const float LOG_2PI_SQ = 3.67575413281869;

float inv_sym2(float a, float b, float d, out float i00, out float i01, out float i11) {
    float det = a * d - b * b, inv = 1.0 / det;
    i00 = d * inv; i01 = -b * inv; i11 = a * inv;
    return det;
}

float loglik2(float n0, float n1, float a, float b, float d) {
    float i00, i01, i11;
    float det = inv_sym2(a, b, d, i00, i01, i11);
    return -0.5 * (n0 * n0 * i00 + 2.0 * n0 * n1 * i01 + n1 * n1 * i11) - 0.5 * (LOG_2PI_SQ + log(det));
}

// range-bearing prediction and Jacobians (slamcore.models.range_bearing.RangeBearing.terms)
void rb_terms(float x, float y, float th, float lx, float ly, out float zr, out float zb, out float Hm[4],
              out float Hs[6]) {
    float c = cos(th), s = sin(th);
    float dpx = -OX * s - OY * c, dpy = OX * c - OY * s;
    float dx = lx - (x + OX * c - OY * s), dy = ly - (y + OX * s + OY * c);
    float q = max(dx * dx + dy * dy, 1e-18), r = sqrt(q);
    Hm[0] = dx / r; Hm[1] = dy / r; Hm[2] = -dy / q; Hm[3] = dx / q;
    zr = r;
    zb = wrap(atan(dy, dx) - th - YAW);
    Hs[0] = -Hm[0]; Hs[1] = -Hm[1]; Hs[2] = -(Hm[0] * dpx + Hm[1] * dpy);
    Hs[3] = -Hm[2]; Hs[4] = -Hm[3]; Hs[5] = -(Hm[2] * dpx + Hm[3] * dpy) - 1.0;
}

void quad23(float H[6], float R[6], out float o0, out float o1, out float o2) {
    float u0 = H[0] * R[0] + H[1] * R[1] + H[2] * R[2], u1 = H[0] * R[1] + H[1] * R[3] + H[2] * R[4];
    float u2 = H[0] * R[2] + H[1] * R[4] + H[2] * R[5];
    float v0 = H[3] * R[0] + H[4] * R[1] + H[5] * R[2], v1 = H[3] * R[1] + H[4] * R[3] + H[5] * R[4];
    float v2 = H[3] * R[2] + H[4] * R[4] + H[5] * R[5];
    o0 = u0 * H[0] + u1 * H[1] + u2 * H[2]; o1 = u0 * H[3] + u1 * H[4] + u2 * H[5];
    o2 = v0 * H[3] + v1 * H[4] + v2 * H[5];
}
