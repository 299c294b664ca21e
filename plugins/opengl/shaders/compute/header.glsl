// The compute mode's layout (prepended after common.glsl): a field of host shape (M, r...) is (r..., M) in its
// storage buffer, particle fastest, as the OpenCL backend's; AT(a, r) is particle m's entry r. The step's inputs are
// storage buffers z, ids and desc. Constants (#define): WG, the work-group size.

layout(local_size_x = WG) in;

#define AT(a, r) a[(r) * M + m]
#define Z(i) z[i]
#define IDS(i) ids[i]
#define DESC(i) desc[i]
