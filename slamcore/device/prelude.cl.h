// The OpenCL C side of slamcore's shared device math (docs/architecture.md, "Device math, once"): the few names
// the shared bodies (*.h beside this file) use where OpenCL C and GLSL 3.30 spell things differently.

#define FN inline
#define V2 float2
#define V3 float3
#define V4 float4
#define UV4 uint4
#define MAKE2(a, b) ((float2)((a), (b)))
#define MAKE3(a, b, c) ((float3)((a), (b), (c)))
#define MAKE4(a, b, c, d) ((float4)((a), (b), (c), (d)))
#define MAKEU4(a, b, c, d) ((uint4)((a), (b), (c), (d)))
#define U32(x) ((uint)(x))
#define I32(x) ((int)(x))
#define F32(x) ((float)(x))
#define F32X4(v) convert_float4(v)
#define FABS(x) fabs(x)
#define ATAN2(y, x) atan2((y), (x))
#define NEG_INF (-INFINITY)
#define ID_T long
// a field or input array as a parameter of a shared body, and as the argument of a call: OpenCL C passes the
// kernel's global pointers on (a called function sees no kernel argument); GLSL's buffers and textures are global
#define GPTR(type, name) __global type *name,
#define GARG(name) name,
#define ATOMIC_ADD(a, i, v) atomic_add(&(a)[i], (v))
#define ATOMIC_MIN(a, i, v) atomic_min(&(a)[i], (v))
#define LM_WRITABLE  // every kernel that writes the map passes writable pointers
#define ASSOC_WRITABLE  // and so for assoc
#define DEFSTRUCT(name) typedef struct name name; struct name

typedef struct Wide Wide;
struct Wide { uint hi; uint lo; };

// the 64-bit product of two words as (hi, lo)
inline Wide mul_wide(uint a, uint b) {
    Wide w;
    w.hi = mul_hi(a, b);
    w.lo = a * b;
    return w;
}

// FB5's 64-bit unsigned integers (resample.h): ulong here, uvec2 (lo, hi) in GLSL, which has none
#define U64 ulong
#define U64_OF(lo) ((ulong)(lo))
#define U64_LO(a) ((uint)(a))
inline ulong add64(ulong a, ulong b) { return a + b; }
inline ulong sub64(ulong a, ulong b) { return a - b; }
inline bool le64(ulong a, ulong b) { return a <= b; }
inline ulong mul64(ulong a, uint b) { return a * b; }  // the low 64 bits
inline ulong div64(ulong n, ulong d) { return n / d; }
// floor(a b / 2^s) (its low 64 bits), 0 < s < 32
inline ulong mul_shr(uint a, ulong b, uint s) { return (mul_hi((ulong)a, b) << (64 - s)) | (((ulong)a * b) >> s); }
// x rounded to an integer, half to even (0 <= x < 2^64)
inline ulong u64_rte(float x) { return convert_ulong_rte(x); }

// work-group memory's barrier and the max (resample.h's trees and scan)
#define BARRIER() barrier(CLK_LOCAL_MEM_FENCE)
#define FMAX(a, b) fmax((a), (b))
#define ISFINITE(x) isfinite(x)
#define POS_INF INFINITY
#define F32_BITS(i) as_float(i)  // an int's bits as a float (the summary's particle index)
