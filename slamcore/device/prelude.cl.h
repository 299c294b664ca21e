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
