// Philox4x32-10 (Salmon et al. 2011), uniforms and Box-Muller normals on slamcore's counter layout
// (slamcore.rng; docs/architecture.md "Random numbers"), for both APIs. uint arithmetic only, so every word
// equals slamcore.rng.philox4x32_10's.

#define PI_F 3.14159265358979323846f
#define TWO_PI_F 6.28318530717958647692f

// wrap_angle of slamcore.models.motion: a + 2 pi floor((pi - a) / (2 pi)), in (-pi, pi]
FN float wrap(float a) { return a + TWO_PI_F * floor((PI_F - a) * (1.0f / TWO_PI_F)); }

FN UV4 philox(UV4 c, uint k0, uint k1) {
    for (int r = 0; r < 10; ++r) {
        if (r > 0) { k0 += 0x9E3779B9u; k1 += 0xBB67AE85u; }
        Wide w0 = mul_wide(0xD2511F53u, c.x);
        Wide w1 = mul_wide(0xCD9E8D57u, c.z);
        c = MAKEU4(w1.hi ^ c.y ^ k0, w1.lo, w0.hi ^ c.w ^ k1, w0.lo);
    }
    return c;
}

// ((w >> 9) + 0.5) * 2^-23: exact in float32, strictly inside (0, 1)
FN V4 to_uniform(UV4 w) { return (F32X4(w >> 9u) + 0.5f) * 1.1920928955078125e-07f; }

// four standard normals by Box-Muller on (u0, u1) and (u2, u3), as slamcore.rng.box_muller
FN V4 box_muller(V4 u) {
    float r01 = sqrt(-2.0f * log(u.x)), r23 = sqrt(-2.0f * log(u.z));
    float a01 = TWO_PI_F * u.y, a23 = TWO_PI_F * u.w;
    return MAKE4(r01 * cos(a01), r01 * sin(a01), r23 * cos(a23), r23 * sin(a23));
}

FN V4 normals(uint particle, uint draw, uint block, uint step, uint k0, uint k1) {
    return box_muller(to_uniform(philox(MAKEU4(particle, draw, block, step), k0, k1)));
}
