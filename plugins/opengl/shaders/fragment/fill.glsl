// log_weight = value for every particle (FB5 after a resample: -log M).

uniform float value;
layout(location = 0) out vec4 o_log_weight;

void main() {
    if (!locate()) discard;
    o_log_weight = vec4(value, 0.0, 0.0, 0.0);
}
