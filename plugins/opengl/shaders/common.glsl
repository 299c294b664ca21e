// Shared by every slamcore shader of both modes (prepended after #version and the run's #defines): constants,
// the counter-based generator, Box-Muller and the small linear algebra of the measurement models. Field reads go
// through AT(field, r), particle m's entry r of a field, which each mode defines (compute/header.glsl: storage
// buffers; fragment/header.glsl: textures); the step's inputs through Z(i), IDS(i) and DESC(i).
// Constants (#define): M, L, the models' parameters, the slot sentinels FREE, NEW, IGNORED, GATED
// (slamcore.device.model_constants).

const float PI_F = 3.14159265358979323846;
const float TWO_PI_F = 6.28318530717958647692;

// wrap_angle of slamcore.models.motion: a + 2 pi floor((pi - a) / (2 pi))
float wrap(float a) { return a + TWO_PI_F * floor((PI_F - a) * (1.0 / TWO_PI_F)); }

// the 64-bit product of two words as (hi, lo): umulExtended from GLSL 4.00, else from 16-bit halves (GLSL 3.30)
void mul_wide(uint a, uint b, out uint hi, out uint lo) {
#if __VERSION__ >= 400
    umulExtended(a, b, hi, lo);
#else
    uint a0 = a & 0xFFFFu, a1 = a >> 16u, b0 = b & 0xFFFFu, b1 = b >> 16u;
    uint p00 = a0 * b0, p01 = a0 * b1, p10 = a1 * b0, p11 = a1 * b1;
    uint mid = (p00 >> 16u) + (p01 & 0xFFFFu) + (p10 & 0xFFFFu);
    lo = (mid << 16u) | (p00 & 0xFFFFu);
    hi = p11 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u);
#endif
}

// Philox4x32-10 on uint words, as slamcore.rng.philox4x32_10
uvec4 philox(uvec4 c, uint k0, uint k1) {
    for (int r = 0; r < 10; ++r) {
        if (r > 0) { k0 += 0x9E3779B9u; k1 += 0xBB67AE85u; }
        uint hi0, lo0, hi1, lo1;
        mul_wide(0xD2511F53u, c.x, hi0, lo0);
        mul_wide(0xCD9E8D57u, c.z, hi1, lo1);
        c = uvec4(hi1 ^ c.y ^ k0, lo1, hi0 ^ c.w ^ k1, lo0);
    }
    return c;
}

vec4 to_uniform(uvec4 w) { return (vec4(w >> 9u) + 0.5) * 1.1920928955078125e-07; }

vec4 box_muller(vec4 u) {
    float r01 = sqrt(-2.0 * log(u.x)), r23 = sqrt(-2.0 * log(u.z));
    float a01 = TWO_PI_F * u.y, a23 = TWO_PI_F * u.w;
    return vec4(r01 * cos(a01), r01 * sin(a01), r23 * cos(a23), r23 * sin(a23));
}

vec4 normals(uint particle, uint draw, uint block, uint step, uint k0, uint k1) {
    return box_muller(to_uniform(philox(uvec4(particle, draw, block, step), k0, k1)));
}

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
