// FB5's gather: dst(r, m) = src(r, ancestor[m]) for the R entries a particle of one field (T: float or int).

layout(std430, binding = 0) readonly buffer Src { T src[]; };
layout(std430, binding = 1) writeonly buffer Dst { T dst[]; };
layout(std430, binding = 2) readonly buffer Anc { int ancestor[]; };
uniform int R;

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    int a = ancestor[m];
    for (int r = 0; r < R; ++r) dst[r * M + m] = src[r * M + a];
}
