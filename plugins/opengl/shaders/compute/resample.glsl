// FB5 resampling's dispatch in GLSL compute shaders: one shader, one entry per stage, picked by STAGE (#define);
// its math is slamcore/device/resample.h (docs/architecture.md "Device math, once"). Weights: strided sums and
// trees in shared memory (WG invocations a group; one group combines the partials) give max(lw), s1 and s2;
// normalisation and N_eff stay on the GPU. Ancestors: the quantised weights (uvec2 64-bit integers) scanned in
// groups (a group's scan, one group scanning the groups' totals, the offsets added), then searched.

layout(std430, binding = 0) buffer LogWeight { float lw[]; };
layout(std430, binding = 1) buffer Partials { float part[]; };
layout(std430, binding = 2) buffer Stats { float stats[]; };
layout(std430, binding = 3) buffer Q { uvec2 q[]; };
layout(std430, binding = 4) buffer Tot { uvec2 tot[]; };  // the groups' offsets, tot[groups] the total
layout(std430, binding = 5) buffer Ancestor { int ancestor[]; };
layout(std430, binding = 6) buffer Q2 { uvec2 q2[]; };
layout(std430, binding = 7) readonly buffer Pose { float pose[]; };
uniform int n;
uniform int groups;
uniform int sums;  // stage 2: the sums (1) or the max (0); stages 4 and 6: scan q2 (1) or q (0)
uniform uint step;
uniform uint k0;
uniform uint k1;
uniform int scheme;
uniform float fill_value;
uniform float neff_min;  // a pipelined step decides here: N_eff (stats[4]) >= neff_min keeps every particle

#define KEEP(i) (stats[4] >= neff_min)
#define CDF(name) int name,  // 0: q, 1: q2
#define CDF_AT(name, i) ((name) == 0 ? q[i] : q2[i])

shared float group_f[5 * WG];
shared uvec2 group_u[WG];

#include "device:resample.h"

#if STAGE == 12
shared float group_s[SUMMARY_SUMS * WG];
shared float box[7 * WG];  // -min(ex, ey, eth), max(ex, ey, eth), the count (SUMMARY_FOLD)
shared float top_lw[WG];
shared int top_m[WG];
#endif

void main() {
    int l = int(gl_LocalInvocationID.x), g = int(gl_WorkGroupID.x), i = int(gl_GlobalInvocationID.x);
    int stride = int(gl_NumWorkGroups.x) * WG;
#if STAGE == 0  // partial max
    float v = NEG_INF;
    for (int k = i; k < n; k += stride) v = max(v, lw[k]);
    group_f[l] = v;
    GROUP_MAX(group_f, l);
    if (l == 0) part[g] = group_f[0];
#elif STAGE == 1  // partial s1, s2
    vec2 s = strided_weight_sums(i, n, stride, stats[0]);
    group_f[l] = s.x; group_f[WG + l] = s.y;
    GROUP_SUMS(group_f, l, 2);
    if (l == 0) { part[2 * g] = group_f[0]; part[2 * g + 1] = group_f[WG]; }
#elif STAGE == 2  // one group: the totals; stats = (max, s1, s2, log-sum-exp, N_eff)
    Kahan s1 = kahan(sums == 1 ? 0.0 : NEG_INF), s2 = kahan(0.0);
    for (int k = l; k < groups; k += WG) {
        if (sums == 1) { s1 = kahan_add(s1, part[2 * k]); s2 = kahan_add(s2, part[2 * k + 1]); }
        else s1.s = max(s1.s, part[k]);
    }
    group_f[l] = s1.s; group_f[WG + l] = s2.s;
    if (sums == 1) GROUP_SUMS(group_f, l, 2);
    else GROUP_MAX(group_f, l);
    if (l == 0) {
        if (sums == 0) stats[0] = group_f[0];
        else {
            stats[1] = group_f[0]; stats[2] = group_f[WG];
            stats[3] = log_sum_exp(stats[0], group_f[0]); stats[4] = neff_of(group_f[0], group_f[WG]);
        }
    }
#elif STAGE == 3  // normalise; the quantised weight; ancestor = own index
    if (i < M) {
        float v = lw[i] - stats[3];
        lw[i] = v;
        q[i] = quantise(v);
        ancestor[i] = i;
    }
#elif STAGE == 4  // inclusive scan of q (q2 with sums == 1) in groups; tot[g] = the group's total
    group_u[l] = i < n ? CDF_AT(sums, i) : uvec2(0u);
    GROUP_SCAN(group_u, l);
    if (i < n) { if (sums == 1) q2[i] = group_u[l]; else q[i] = group_u[l]; }
    if (l == WG - 1) tot[g] = group_u[l];
#elif STAGE == 5  // one group: exclusive scan of the group totals, and tot[groups] = their total
    uvec2 carry = uvec2(0u);
    for (int base = 0; base < groups; base += WG) {
        int k = base + l;
        uvec2 own = k < groups ? tot[k] : uvec2(0u);
        group_u[l] = own;
        GROUP_SCAN(group_u, l);
        if (k < groups) tot[k] = sub64(add64(carry, group_u[l]), own);
        uvec2 last = group_u[WG - 1];
        barrier();
        carry = add64(carry, last);
    }
    if (l == 0) tot[groups] = carry;
#elif STAGE == 6  // add the group offsets
    if (i < n) { if (sums == 1) q2[i] = add64(q2[i], tot[g]); else q[i] = add64(q[i], tot[g]); }
#elif STAGE == 7  // ancestors from q's cumulative sums
    if (i < M && KEEP(i)) ancestor[i] = i;
    else if (i < M) ancestor[i] = draw_ancestor(0, scheme, i, step, k0, k1);
#elif STAGE == 8  // residual, part 1 (the weights' total in tot[groups]): copies to q2, residuals in place
    if (i < M) {
        Split s = split_weight(q[i], tot[groups]);
        q[i] = s.resid;
        q2[i] = s.copies;
    }
#elif STAGE == 9  // residual, part 2: q2 = the copies' cumulative sums, q = the residuals'
    if (i < M && KEEP(i)) ancestor[i] = i;
    else if (i < M) ancestor[i] = residual_ancestor(1, 0, i, step, k0, k1);
#elif STAGE == 10  // log weights after resampling: -log M
    if (i < M && !KEEP(i)) lw[i] = fill_value;
#elif STAGE == 11  // the estimate (slamcore.scheduler.weighted_mean_pose): partial sums of pose_terms and
    // w = exp(lw - max), max in stats[0]; part[5g..5g+4]; the host adds the groups'
    Kahan acc[5];
    for (int k = 0; k < 5; ++k) acc[k] = kahan(0.0);
    for (int m = i; m < M; m += stride) {
        float w = weight_terms(lw[m], stats[0]).x;
        vec4 t = pose_terms(w, AT(pose, 0), AT(pose, 1), AT(pose, 2));
        float v[5] = float[5](t.x, t.y, t.z, t.w, w);
        for (int k = 0; k < 5; ++k) acc[k] = kahan_add(acc[k], v[k]);
    }
    for (int k = 0; k < 5; ++k) group_f[k * WG + l] = acc[k].s;
    GROUP_SUMS(group_f, l, 5);
    if (l == 0) for (int k = 0; k < 5; ++k) part[5 * g + k] = group_f[k * WG];
#elif STAGE == 12  // the particle summary (slamcore.pose_estimate.ParticleSummary), as OpenCL's summary_partial:
    // part[SUMMARY_OUT g ..] the group's sums, box, count, best log weight and particle; then the reference pose
    const float rx = pose[0], ry = pose[M], rth = pose[2 * M];
    Kahan s[SUMMARY_SUMS];
    for (int k = 0; k < SUMMARY_SUMS; ++k) s[k] = kahan(0.0);
    float lo[3] = float[3](POS_INF, POS_INF, POS_INF), hi[3] = float[3](NEG_INF, NEG_INF, NEG_INF);
    float bad = 0.0, best = NEG_INF;
    int arg = M;
    for (int m = i; m < M; m += stride)
        SUMMARY_ADD(s, lo, hi, bad, best, arg, m, AT(pose, 0), AT(pose, 1), AT(pose, 2), lw[m], stats[0], rx, ry,
                    rth);
    SUMMARY_FOLD(group_s, box, top_lw, top_m, s, lo, hi, bad, best, arg, l);
    if (l == 0) {
        if (g == 0) {
            int r = SUMMARY_OUT * int(gl_NumWorkGroups.x);
            part[r] = rx; part[r + 1] = ry; part[r + 2] = rth;
        }
        SUMMARY_STORE(part, SUMMARY_OUT * g, group_s, box, top_lw, top_m);
    }
#endif
}
