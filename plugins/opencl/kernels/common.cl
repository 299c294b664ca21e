// Shared by every slamcore OpenCL kernel: the layout of fields and the core's shared prelude, Philox, algebra and
// measurement models (slamcore/device/). The step's inputs are the kernel arguments z, ids and desc.
//
// Layout: a field of host shape (M, r...) lives on the device as (r..., M): element (m, r) at r * M + m, so the
// work-items of a work-group (consecutive particles) read consecutive addresses. AT(a, r) is particle m's entry r.
// Build-time constants (-D): M particles, L map slots, E descriptor components, the model constants of
// slamcore's FilterSpec and the slot sentinels FREE, NEW, IGNORED, GATED (slamcore.device.model_constants).

#define AT(a, r) (a)[(r) * M + m]
#include "device:prelude.cl.h"
#include "device:philox.h"
#define Z(i) z[i]
#define IDS(i) ids[i]
#define DESC(i) desc[i]
#include "device:linalg.h"
#include "device:measure.h"

// The generator's raw words for given counters (the tests compare them with slamcore.rng for many counters).
__kernel void rng_words(__global const uint4 *counters, __global uint4 *out, const uint k0, const uint k1,
                        const int n) {
    int i = get_global_id(0);
    if (i < n) out[i] = philox(counters[i], k0, k1);
}
