// Shared by every slamcore shader of both modes (prepended after #version and the run's #defines): the core's
// shared prelude, Philox and small algebra (slamcore/device/). The shared bodies read fields through AT(field, r), particle m's entry r of a field, which each mode defines (compute/header.glsl: storage
// buffers; fragment/header.glsl: textures), and the step's inputs through Z(i), IDS(i) and DESC(i); a shader that
// needs the measurement models or a block's body includes it ("device:measure.h", ...) after its mode's header.
// Constants (#define): M, L, the models' parameters, the slot sentinels FREE, NEW, IGNORED, GATED
// (slamcore.device.model_constants).

#include "device:prelude.glsl.h"
#include "device:philox.h"

#include "device:linalg.h"
