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
