#version 330 core
// Two render targets: the grey image, and the world point under each pixel (for the run's ground truth).
uniform sampler2DArray textures;
in vec2 v_uv;
in vec3 v_world;
flat in float v_layer;
layout(location = 0) out vec4 grey;
layout(location = 1) out vec4 world;

void main() {
    float g = texture(textures, vec3(v_uv, v_layer)).r;
    grey = vec4(g, g, g, 1.0);
    world = vec4(v_world, 1.0);
}
