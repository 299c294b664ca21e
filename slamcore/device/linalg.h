// The small closed-form algebra of the measurement models (slamcore/reference/linalg.py), for both APIs.

#define LOG_2PI_SQ 3.67575413281869f  // 2 log(2 pi)

// the inverse (i00, i01; i01, i11) and determinant of the symmetric 2x2 (a, b; b, d)
DEFSTRUCT(Inv2) { float i00; float i01; float i11; float det; };

FN Inv2 inv_sym2(float a, float b, float d) {
    Inv2 o;
    o.det = a * d - b * b;
    float inv = 1.0f / o.det;
    o.i00 = d * inv; o.i01 = -b * inv; o.i11 = a * inv;
    return o;
}

// n^T S^-1 n of an innovation n under the symmetric 2x2 S = (a, b; b, d)
FN float mahalanobis2(float n0, float n1, Inv2 s) {
    return n0 * n0 * s.i00 + 2.0f * n0 * n1 * s.i01 + n1 * n1 * s.i11;
}

// the Gaussian log-likelihood of innovation (n0, n1) under S = (a, b; b, d)
FN float loglik2(float n0, float n1, float a, float b, float d) {
    Inv2 s = inv_sym2(a, b, d);
    return -0.5f * mahalanobis2(n0, n1, s) - 0.5f * (LOG_2PI_SQ + log(s.det));
}

// H R H^T (x, y, z: the symmetric 2x2) for a 2x3 H (row-major) and the symmetric 3x3 R = (xx, xy, xt, yy, yt, tt)
FN V3 quad23(float H[6], float R[6]) {
    float u0 = H[0] * R[0] + H[1] * R[1] + H[2] * R[2], u1 = H[0] * R[1] + H[1] * R[3] + H[2] * R[4];
    float u2 = H[0] * R[2] + H[1] * R[4] + H[2] * R[5];
    float v0 = H[3] * R[0] + H[4] * R[1] + H[5] * R[2], v1 = H[3] * R[1] + H[4] * R[3] + H[5] * R[4];
    float v2 = H[3] * R[2] + H[4] * R[4] + H[5] * R[5];
    return MAKE3(u0 * H[0] + u1 * H[1] + u2 * H[2], u0 * H[3] + u1 * H[4] + u2 * H[5],
                 v0 * H[3] + v1 * H[4] + v2 * H[5]);
}
