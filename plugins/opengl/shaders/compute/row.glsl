// One particle's entries of a field (T: float or int), dst[r] = src(r, particle): what a sensor adapter that
// reads the best particle's map needs, without reading back the other particles.

layout(std430, binding = 0) readonly buffer Src { T src[]; };
layout(std430, binding = 1) writeonly buffer Dst { T dst[]; };
uniform int R;
uniform int particle;

void main() {
    int r = int(gl_GlobalInvocationID.x);
    if (r < R) dst[r] = src[r * M + particle];
}
