// FB5's N_eff in fragment mode, one texel: neff_of (slamcore/device/resample.h) of the sum pyramid's top
// (t_sums), in float32 on the GPU, so that the host's decision (block sync) and the passes' (pipelined) read the
// same number.

#include "device:resample.h"

uniform sampler2D t_sums;
layout(location = 0) out vec4 o_neff;

void main() {
    vec2 s = texelFetch(t_sums, ivec2(0), 0).rg;
    o_neff = vec4(neff_of(s.x, s.y), 0.0, 0.0, 0.0);
}
