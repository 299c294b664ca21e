#version 330 core
// The textured room seen through the pinhole camera: world position in, clip position out.
uniform mat4 mvp;
in vec3 in_pos;
in vec2 in_uv;
in float in_layer;
out vec2 v_uv;
out vec3 v_world;
flat out float v_layer;

void main() {
    v_uv = in_uv;
    v_world = in_pos;
    v_layer = in_layer;
    gl_Position = mvp * vec4(in_pos, 1.0);
}
