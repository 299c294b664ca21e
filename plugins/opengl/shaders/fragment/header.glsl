// The fragment mode's layout (prepended after common.glsl). Particle m of a field is texel (m mod GRID_W, m div GRID_W) of a
// GRID_W x GRID_H tile; a field with T tiles (one a map slot, or a group of four observations for assoc) puts tile t at
// tile column t mod TILES_X, tile row t div TILES_X. A tile's texel holds up to four of the field's entries (a plane);
// fields with more are split over several textures (pose_cov0..2, lm_cov0..2). AT(a, r) reads particle m's
// entry r as the compute mode's does, through the accessor of the same name. Step inputs are R32F / R32I data
// textures, entry i at (i mod DATA_W, i div DATA_W). Constants (#define): GRID_W, GRID_H, TILES_X, DATA_W.

uniform sampler2D t_pose, t_pose_pred, t_pose_cov0, t_pose_cov1, t_pose_cov2, t_log_weight;
uniform sampler2D t_lm_mean, t_lm_cov0, t_lm_cov1, t_lm_cov2, t_lm_anchor, t_lm_desc;
uniform isampler2D t_lm_id, t_lm_exist, t_lm_count, t_assoc, t_ancestor;
uniform sampler2D t_z, t_desc, t_u, t_sd, t_d0, t_jac;
uniform isampler2D t_ids;

ivec2 texel(int m, int t) { return ivec2((t % TILES_X) * GRID_W + m % GRID_W, (t / TILES_X) * GRID_H + m / GRID_W); }
ivec2 data_texel(int i) { return ivec2(i % DATA_W, i / DATA_W); }
float fetch_f(sampler2D s, int i) { return texelFetch(s, data_texel(i), 0).r; }
int fetch_i(isampler2D s, int i) { return texelFetch(s, data_texel(i), 0).r; }

#define AT(a, r) a(m, r)
#define Z(i) fetch_f(t_z, i)
#define IDS(i) fetch_i(t_ids, i)
#define DESC(i) fetch_f(t_desc, i)
#define U(i) fetch_f(t_u, i)
#define SD(i) fetch_f(t_sd, i)
#define D0(i) fetch_f(t_d0, i)
#define JAC(i) fetch_f(t_jac, i)

// entry s (of up to 12) of a texel split over three planes
float plane3(sampler2D p0, sampler2D p1, sampler2D p2, ivec2 p, int s) {
    return s < 4 ? texelFetch(p0, p, 0)[s] : s < 8 ? texelFetch(p1, p, 0)[s - 4] : texelFetch(p2, p, 0)[s - 8];
}

float pose(int m, int r) { return texelFetch(t_pose, texel(m, 0), 0)[r]; }
float pose_pred(int m, int r) { return texelFetch(t_pose_pred, texel(m, 0), 0)[r]; }
float pose_cov(int m, int r) { return plane3(t_pose_cov0, t_pose_cov1, t_pose_cov2, texel(m, 0), r); }
float log_weight(int m, int r) { return texelFetch(t_log_weight, texel(m, 0), 0).r; }
float lm_mean(int m, int r) { return texelFetch(t_lm_mean, texel(m, r / LD), 0)[r % LD]; }
float lm_cov(int m, int r) { return plane3(t_lm_cov0, t_lm_cov1, t_lm_cov2, texel(m, r / (LD * LD)), r % (LD * LD)); }
float lm_anchor(int m, int r) { return LA > 0 ? texelFetch(t_lm_anchor, texel(m, r / max(LA, 1)), 0)[r % max(LA, 1)] : 0.0; }
float lm_desc(int m, int r) { return texelFetch(t_lm_desc, texel(m, r), 0).r; }
int lm_id(int m, int r) { return texelFetch(t_lm_id, texel(m, r), 0).r; }
int lm_exist(int m, int r) { return texelFetch(t_lm_exist, texel(m, r), 0).r; }
int lm_count(int m, int r) { return texelFetch(t_lm_count, texel(m, 0), 0).r; }
int assoc(int m, int k) { return texelFetch(t_assoc, texel(m, k >> 2), 0)[k & 3]; }
int ancestor_of(int m) { return texelFetch(t_ancestor, texel(m, 0), 0).r; }

// this fragment's particle and tile; fragments of the padding (m >= M) or past the last tile are discarded
uniform int tiles;
int frag_m, frag_t;
bool locate() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    frag_m = p.x % GRID_W + (p.y % GRID_H) * GRID_W;
    frag_t = p.x / GRID_W + (p.y / GRID_H) * TILES_X;
    return frag_m < M && frag_t < tiles;
}
