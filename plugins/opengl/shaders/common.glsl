// Shared by every slamcore compute shader (prepended after #version and the run's #defines).
// Layout as the OpenCL backend's: a field of host shape (M, r...) is (r..., M) in its storage buffer, particle
// fastest; AT(a, r) is particle m's entry r. Constants (#define): M, L, WG, the models' parameters.

layout(local_size_x = WG) in;

#define AT(a, r) a[(r) * M + m]
#define FREE (-1)
#define NEW (-1)
const float PI_F = 3.14159265358979323846;
const float TWO_PI_F = 6.28318530717958647692;

// wrap_angle of slamcore.models.motion: a + 2 pi floor((pi - a) / (2 pi))
float wrap(float a) { return a + TWO_PI_F * floor((PI_F - a) * (1.0 / TWO_PI_F)); }

// Philox4x32-10 on uint words (umulExtended gives the 64-bit products), as slamcore.rng.philox4x32_10
uvec4 philox(uvec4 c, uint k0, uint k1) {
    for (int r = 0; r < 10; ++r) {
        if (r > 0) { k0 += 0x9E3779B9u; k1 += 0xBB67AE85u; }
        uint hi0, lo0, hi1, lo1;
        umulExtended(0xD2511F53u, c.x, hi0, lo0);
        umulExtended(0xCD9E8D57u, c.z, hi1, lo1);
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
