// 64-bit unsigned integers as uvec2 (lo, hi) for GLSL 3.30, which has neither doubles nor 64-bit integers: FB5's
// quantised weights, their cumulative sums and the positions of the draws, as the OpenCL backend's ulong.

uvec2 add64(uvec2 a, uvec2 b) {
    uint lo = a.x + b.x;
    return uvec2(lo, a.y + b.y + (lo < a.x ? 1u : 0u));
}

uvec2 sub64(uvec2 a, uvec2 b) { return uvec2(a.x - b.x, a.y - b.y - (a.x < b.x ? 1u : 0u)); }

bool le64(uvec2 a, uvec2 b) { return a.y < b.y || (a.y == b.y && a.x <= b.x); }

// a b as 96 bits (w0, w1, w2), low word first
uvec3 mul32x64(uint a, uvec2 b) {
    Wide p0 = mul_wide(a, b.x), p1 = mul_wide(a, b.y);
    uint w1 = p0.hi + p1.lo;
    return uvec3(p0.lo, w1, p1.hi + (w1 < p0.hi ? 1u : 0u));
}

// the low 64 bits of v >> s, 0 < s < 32
uvec2 shr96(uvec3 v, uint s) { return uvec2((v.x >> s) | (v.y << (32u - s)), (v.y >> s) | (v.z << (32u - s))); }

// n / d by shift and subtract (d < 2^63)
uvec2 div64(uvec2 n, uvec2 d) {
    uvec2 q = uvec2(0u), r = uvec2(0u);
    for (int i = 63; i >= 0; --i) {
        r = uvec2(r.x << 1u, (r.y << 1u) | (r.x >> 31u));
        r.x |= i >= 32 ? (n.y >> uint(i - 32)) & 1u : (n.x >> uint(i)) & 1u;
        if (le64(d, r)) {
            r = sub64(r, d);
            if (i >= 32) q.y |= 1u << uint(i - 32); else q.x |= 1u << uint(i);
        }
    }
    return q;
}

// round(w 2^40) of a weight w in [0, 1] (round half to even, as convert_ulong_rte): a float32 has 24 significant
// bits, so the split into words is exact
uvec2 quantise(float w) {
    float f = roundEven(w * 1099511627776.0);
    float hi = floor(f * (1.0 / 4294967296.0));
    return uvec2(uint(f - hi * 4294967296.0), uint(hi));
}
