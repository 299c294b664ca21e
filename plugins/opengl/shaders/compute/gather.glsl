// FB5's gather, for up to NF fields of one type in one dispatch: dst_j(r, m) = src_j(r, ancestor[m]) for the R[j]
// entries a particle has of field j (T: float or int). Sources are bound at 0..NF-1, destinations at NF..2NF-1 and
// the ancestors at 2NF; slots a dispatch leaves unused have R[j] = 0.

layout(std430, binding = 0) readonly buffer Src { T v[]; } src[NF];
layout(std430, binding = NF) writeonly buffer Dst { T v[]; } dst[NF];
layout(std430, binding = NF2) readonly buffer Anc { int ancestor[]; };
uniform int R[NF];

void main() {
    int m = int(gl_GlobalInvocationID.x);
    if (m >= M) return;
    int a = ancestor[m];
    for (int j = 0; j < NF; ++j)
        for (int r = 0; r < R[j]; ++r) dst[j].v[r * M + m] = src[j].v[r * M + a];
}
