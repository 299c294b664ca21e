// The GLSL side of slamcore's shared device math (docs/architecture.md, "Device math, once"): the few names the
// shared bodies (*.h beside this file) use where OpenCL C and GLSL 3.30 spell things differently.

#define FN
#define V2 vec2
#define V3 vec3
#define V4 vec4
#define UV4 uvec4
#define MAKE2(a, b) vec2(a, b)
#define MAKE3(a, b, c) vec3(a, b, c)
#define MAKE4(a, b, c, d) vec4(a, b, c, d)
#define MAKEU4(a, b, c, d) uvec4(a, b, c, d)
#define U32(x) uint(x)
#define I32(x) int(x)
#define F32(x) float(x)
#define F32X4(v) vec4(v)
#define FABS(x) abs(x)
#define ATAN2(y, x) atan(y, x)
#define NEG_INF (-1.0 / 0.0)
#define ID_T int
// a field or input array as a parameter of a shared body, and as the argument of a call: nothing in GLSL, whose
// buffers and textures are global (OpenCL C passes global pointers)
#define GPTR(type, name)
#define GARG(name)
#define ATOMIC_ADD(a, i, v) atomicAdd(a[i], v)
#define ATOMIC_MIN(a, i, v) atomicMin(a[i], v)
#define DEFSTRUCT(name) struct name

struct Wide { uint hi; uint lo; };

// the 64-bit product of two words as (hi, lo): umulExtended from GLSL 4.00, else from 16-bit halves (GLSL 3.30)
Wide mul_wide(uint a, uint b) {
    Wide w;
#if __VERSION__ >= 400
    umulExtended(a, b, w.hi, w.lo);
#else
    uint a0 = a & 0xFFFFu, a1 = a >> 16u, b0 = b & 0xFFFFu, b1 = b >> 16u;
    uint p00 = a0 * b0, p01 = a0 * b1, p10 = a1 * b0, p11 = a1 * b1;
    uint mid = (p00 >> 16u) + (p01 & 0xFFFFu) + (p10 & 0xFFFFu);
    w.lo = (mid << 16u) | (p00 & 0xFFFFu);
    w.hi = p11 + (p01 >> 16u) + (p10 >> 16u) + (mid >> 16u);
#endif
    return w;
}

// FB5's 64-bit unsigned integers (resample.h) as uvec2 (lo, hi): GLSL 3.30 has neither 64-bit integers nor
// doubles (OpenCL C's ulong in prelude.cl.h)
#define U64 uvec2
#define U64_OF(lo) uvec2(lo, 0u)
#define U64_LO(a) (a).x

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

uvec2 mul64(uvec2 a, uint b) { return mul32x64(b, a).xy; }  // the low 64 bits

// floor(a b / 2^s) (its low 64 bits), 0 < s < 32
uvec2 mul_shr(uint a, uvec2 b, uint s) {
    uvec3 v = mul32x64(a, b);
    return uvec2((v.x >> s) | (v.y << (32u - s)), (v.y >> s) | (v.z << (32u - s)));
}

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

// x rounded to an integer, half to even (0 <= x < 2^64; a float32's 24 significant bits split into words exactly)
uvec2 u64_rte(float x) {
    float f = roundEven(x);
    float hi = floor(f * (1.0 / 4294967296.0));
    return uvec2(uint(f - hi * 4294967296.0), uint(hi));
}

// work-group memory's barrier and the max (resample.h's trees and scan, compute shaders)
#define BARRIER() barrier()
#define FMAX(a, b) max(a, b)
#define ISFINITE(x) (!isnan(x) && !isinf(x))
#define POS_INF (1.0 / 0.0)
#define F32_BITS(i) intBitsToFloat(i)  // an int's bits as a float (the summary's particle index)
