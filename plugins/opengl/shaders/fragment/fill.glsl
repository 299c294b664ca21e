// log_weight = value for every particle (FB5 after a resample: -log M), unless a pipelined step keeps them all:
// N_eff (t_neff) >= neff_min leaves log_weight as FB5 normalised it (neff_min is +inf otherwise).

uniform float value;
uniform sampler2D t_neff;
uniform float neff_min;
layout(location = 0) out vec4 o_log_weight;

void main() {
    if (!locate()) discard;
    int m = frag_m;
    bool keep = texelFetch(t_neff, ivec2(0), 0).r >= neff_min;
    o_log_weight = vec4(keep ? AT(log_weight, 0) : value, 0.0, 0.0, 0.0);
}
