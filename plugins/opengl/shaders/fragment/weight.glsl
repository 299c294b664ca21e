// FB3's weights in fragment mode: a particle pass adding to log_weight the terms of observations [k_begin, k_end)
// (slamcore/device/estimate.h: the gate's penalty for an outlier, a match's log-likelihood unless FB2 weighed it),
// and the new-landmark penalty under maximum likelihood.

uniform int k_begin;
uniform int k_end;
layout(location = 0) out vec4 o_log_weight;

#include "device:measure.h"
#include "device:estimate.h"

void main() {
    if (!locate()) discard;
    int m = frag_m;
    float lw = 0.0;
    int fresh = 0;
    for (int k = k_begin; k < k_end; ++k) {
        int a = AT(assoc, k);
        fresh += a == NEW ? 1 : 0;
        lw += obs_log_weight(m, k, a);
    }
#if ASSOC_ML
    lw += float(fresh) * LOG_P0;
#endif
    o_log_weight = vec4(AT(log_weight, 0) + lw, 0.0, 0.0, 0.0);
}
