// FB5 resampling's dispatch in OpenCL C: its math is slamcore/device/resample.h (docs/architecture.md "Device math,
// once"). Weights: two-stage reductions (WG work-items a group, each summing a strided run with Kahan compensation,
// then a tree in local memory; one group combines the partials) give max(lw), s1 and s2; normalisation and N_eff
// follow on the device, and only N_eff goes to the host. Ancestors: the quantised weights scanned in groups of WG
// (a group's scan, one group scanning the groups' totals, the offsets added), then searched.

#define WG 256
#define CDF(name) __global const ulong *name,
#define CDF_AT(name, i) (name)[i]
#include "device:resample.h"

// stage 1 of max(lw): out[g] = max over the group's strided share
__kernel void lw_max_partial(__global const float *lw, __global float *out, const int n) {
    __local float group_f[WG];
    int l = get_local_id(0), stride = get_global_size(0);
    float v = -INFINITY;
    for (int i = get_global_id(0); i < n; i += stride) v = fmax(v, lw[i]);
    group_f[l] = v;
    GROUP_MAX(group_f, l);
    if (l == 0) out[get_group_id(0)] = group_f[0];
}

// stage 1 of the sums: out[2g] = s1, out[2g + 1] = s2 of the group's strided share; top = stats[0]
__kernel void lw_sums_partial(__global const float *lw, __global const float *stats, __global float *out,
                              const int n) {
    __local float group_f[2 * WG];
    int l = get_local_id(0), g = get_group_id(0), stride = get_global_size(0);
    float2 s = strided_weight_sums(lw, get_global_id(0), n, stride, stats[0]);
    group_f[l] = s.x; group_f[WG + l] = s.y;
    GROUP_SUMS(group_f, l, 2);
    if (l == 0) { out[2 * g] = group_f[0]; out[2 * g + 1] = group_f[WG]; }
}

// stage 2 (one group): stats[0] = max of the partials; or, with sums, stats[1], stats[2] = s1, s2,
// stats[3] = log-sum-exp of lw, stats[4] = N_eff
__kernel void lw_finish(__global const float *part, __global float *stats, const int groups, const int sums) {
    __local float group_f[2 * WG];
    int l = get_local_id(0);
    Kahan s1 = kahan(sums ? 0.0f : -INFINITY), s2 = kahan(0.0f);
    for (int i = l; i < groups; i += WG) {
        if (sums) { s1 = kahan_add(s1, part[2 * i]); s2 = kahan_add(s2, part[2 * i + 1]); }
        else s1.s = fmax(s1.s, part[i]);
    }
    group_f[l] = s1.s; group_f[WG + l] = s2.s;
    if (sums) GROUP_SUMS(group_f, l, 2);
    else GROUP_MAX(group_f, l);
    if (l > 0) return;
    if (!sums) stats[0] = group_f[0];
    else {
        stats[1] = group_f[0]; stats[2] = group_f[WG];
        stats[3] = log_sum_exp(stats[0], group_f[0]);
        stats[4] = neff_of(group_f[0], group_f[WG]);
    }
}

// lw -= log-sum-exp; the quantised weight; ancestor = own index (FB5 that does not resample)
__kernel void lw_normalize(__global float *lw, __global const float *stats, __global ulong *q,
                           __global int *ancestor) {
    int m = get_global_id(0);
    if (m >= M) return;
    float v = lw[m] - stats[3];
    lw[m] = v;
    q[m] = quantise(v);
    ancestor[m] = m;
}

// inclusive scan of a[0..n) in groups of WG; tot[g] = the group's total
__kernel void scan_groups(__global ulong *a, __global ulong *tot, const int n) {
    __local ulong group_u[WG];
    int l = get_local_id(0), i = get_global_id(0);
    group_u[l] = i < n ? a[i] : 0;
    GROUP_SCAN(group_u, l);
    if (i < n) a[i] = group_u[l];
    if (l == WG - 1) tot[get_group_id(0)] = group_u[l];
}

// one group: exclusive scan of the group totals, in place
__kernel void scan_totals(__global ulong *tot, const int groups) {
    __local ulong group_u[WG];
    int l = get_local_id(0);
    ulong carry = 0;
    for (int base = 0; base < groups; base += WG) {
        int i = base + l;
        ulong own = i < groups ? tot[i] : 0;
        group_u[l] = own;
        GROUP_SCAN(group_u, l);
        if (i < groups) tot[i] = carry + group_u[l] - own;
        ulong last = group_u[WG - 1];
        barrier(CLK_LOCAL_MEM_FENCE);
        carry += last;
    }
}

__kernel void scan_add(__global ulong *a, __global const ulong *tot, const int n) {
    int i = get_global_id(0);
    if (i < n) a[i] += tot[get_group_id(0)];
}

// keep: a pipelined step decides on the device (stats[4] = N_eff >= neff_min: keep every particle, ancestor = own
// index) instead of reading N_eff back; neff_min = INFINITY always resamples
#define KEEP(j) if (stats[4] >= neff_min) { ancestor[j] = j; return; }

// scheme: SCHEME_SYSTEMATIC, _STRATIFIED or _MULTINOMIAL
__kernel void ancestors(__global const ulong *cdf, __global int *ancestor, const uint step, const uint k0,
                        const uint k1, const int scheme, __global const float *stats, const float neff_min) {
    int j = get_global_id(0);
    if (j >= M) return;
    KEEP(j)
    ancestor[j] = draw_ancestor(cdf, scheme, j, step, k0, k1);
}

// residual resampling, part 1: copies and residuals of the quantised weights q (cdf: their cumulative sums)
__kernel void residual_split(__global const ulong *q, __global const ulong *cdf, __global ulong *copies,
                             __global ulong *resid) {
    int i = get_global_id(0);
    if (i >= M) return;
    Split s = split_weight(q[i], cdf[M - 1]);
    copies[i] = s.copies;
    resid[i] = s.resid;
}

// part 2, from the cumulative sums of the copies and of the residuals
__kernel void residual_ancestors(__global const ulong *copies_cdf, __global const ulong *resid_cdf,
                                 __global int *ancestor, const uint step, const uint k0, const uint k1,
                                 __global const float *stats, const float neff_min) {
    int j = get_global_id(0);
    if (j >= M) return;
    KEEP(j)
    ancestor[j] = residual_ancestor(copies_cdf, resid_cdf, j, step, k0, k1);
}

// every persistent field but log_weight at once (one launch instead of one a field): dst(r, m) = src(r, ancestor[m]).
// A particle's rows are shared among the launch's get_global_size(1) work-items (rows y, y + Y, ...): with one
// work-item a particle, a GPU held too few loads in flight to hide its memory's latency (a 400-landmark map is
// about 5000 rows a particle).
#define GATHER(s, d, R) for (int r = y; r < (R); r += Y) d[r * M + m] = s[r * M + a];
__kernel void gather_all(__global const int *ancestor,
                         __global const float *pose, __global float *pose_to,
                         __global const float *pose_pred, __global float *pose_pred_to,
                         __global const float *pose_cov, __global float *pose_cov_to,
                         __global const float *lm_mean, __global float *lm_mean_to,
                         __global const float *lm_cov, __global float *lm_cov_to,
                         __global const float *lm_anchor, __global float *lm_anchor_to,
                         __global const float *lm_desc, __global float *lm_desc_to,
                         __global const long *lm_id, __global long *lm_id_to,
                         __global const int *lm_exist, __global int *lm_exist_to,
                         __global const int *lm_count, __global int *lm_count_to) {
    int m = get_global_id(0);
    if (m >= M) return;
    const int a = ancestor[m], y = get_global_id(1), Y = get_global_size(1);
    GATHER(pose, pose_to, 3)
    GATHER(pose_pred, pose_pred_to, 3)
    GATHER(pose_cov, pose_cov_to, 9)
    GATHER(lm_mean, lm_mean_to, L * LD)
    GATHER(lm_cov, lm_cov_to, L * LD * LD)
    GATHER(lm_anchor, lm_anchor_to, L * LA)
    GATHER(lm_desc, lm_desc_to, L * E)
    GATHER(lm_id, lm_id_to, L)
    GATHER(lm_exist, lm_exist_to, L)
    GATHER(lm_count, lm_count_to, 1)
}

__kernel void fill_f(__global float *a, const float v, __global const float *stats, const float neff_min) {
    int m = get_global_id(0);
    if (m < M && !(stats[4] >= neff_min)) a[m] = v;
}

// FB5 of a pipelined step in one work-group, up to ONE_GROUP_GROUPS * WG particles (slamcore_opencl's
// FB5_ONE_GROUP): what lw_max_partial, lw_sums_partial, lw_finish, lw_normalize, the scan, ancestors and fill_f
// do in ten launches, in one, with the same additions in the same order (each of the `groups` groups' strided
// sums and tree, then the groups' Kahan sum), so its answer is theirs bit for bit. The scan runs WG at a time with
// a carry. stats[0] is left as the max of the weights it leaves (max(lw - lse) = max(lw) - lse: a subtraction
// keeps the order), so that the estimate's reduction needs no max of its own.
#define ONE_GROUP_GROUPS 64
#define GROUPS_OF_M ((M + WG - 1) / WG)  // the backend's groups below 1024 x WG particles
__kernel void resample_one_group(__global float *lw, __global float *stats, __global ulong *q,
                                 __global int *ancestor, const uint step, const uint k0, const uint k1,
                                 const int scheme, const float neff_min, const float reset) {
    __local float group_f[2 * WG];
    __local float part[2 * ONE_GROUP_GROUPS];
    __local ulong group_u[WG];
    int l = get_local_id(0);
    float v = -INFINITY;
    for (int i = l; i < M; i += WG) v = fmax(v, lw[i]);
    group_f[l] = v;
    GROUP_MAX(group_f, l);
    const float top = group_f[0];
    for (int g = 0; g < GROUPS_OF_M; ++g) {
        float2 s = strided_weight_sums(lw, g * WG + l, M, GROUPS_OF_M * WG, top);
        BARRIER();  // every item has read top (and the last group's sums are in part) before group_f is written
        group_f[l] = s.x; group_f[WG + l] = s.y;
        GROUP_SUMS(group_f, l, 2);
        if (l == 0) { part[2 * g] = group_f[0]; part[2 * g + 1] = group_f[WG]; }
    }
    BARRIER();
    Kahan s1 = kahan(0.0f), s2 = kahan(0.0f);
    for (int i = l; i < GROUPS_OF_M; i += WG) {
        s1 = kahan_add(s1, part[2 * i]);
        s2 = kahan_add(s2, part[2 * i + 1]);
    }
    group_f[l] = s1.s; group_f[WG + l] = s2.s;
    GROUP_SUMS(group_f, l, 2);
    const float lse = log_sum_exp(top, group_f[0]), neff = neff_of(group_f[0], group_f[WG]);
    const int keep = neff >= neff_min;
    if (l == 0) {
        stats[1] = group_f[0]; stats[2] = group_f[WG]; stats[3] = lse; stats[4] = neff;
        stats[0] = keep ? top - lse : reset;
    }
    ulong carry = 0;
    float best = -INFINITY;  // this item's highest final log weight, the first of equal ones, and its particle
    int arg = M;
    for (int base = 0; base < M; base += WG) {  // normalised, quantised, and the inclusive scan of q in place
        int i = base + l;
        ulong own = 0;
        if (i < M) {
            float w = lw[i] - lse;
            own = quantise(w);
            lw[i] = keep ? w : reset;
            ancestor[i] = i;
            if (lw[i] > best) { best = lw[i]; arg = i; }
        }
        group_u[l] = own;
        GROUP_SCAN(group_u, l);
        if (i < M) q[i] = carry + group_u[l];
        ulong last = group_u[WG - 1];
        BARRIER();
        carry += last;
    }
    // stats[5]: the particle of the highest final weight (int bits; the first of equal ones, as numpy's argmax;
    // NaNs passed over), so that its rows can be read with the step's one wait (backend.py `_read_ahead`)
    group_f[l] = best; group_u[l] = (ulong)arg;
    for (int h = WG / 2; h > 0; h >>= 1) {
        BARRIER();
        if (l < h && (group_f[l + h] > group_f[l] || (group_f[l + h] == group_f[l] && group_u[l + h] < group_u[l]))) {
            group_f[l] = group_f[l + h]; group_u[l] = group_u[l + h];
        }
    }
    if (l == 0) stats[5] = as_float((int)group_u[0]);
    barrier(CLK_GLOBAL_MEM_FENCE);  // the whole cumulative distribution, for every item's search
    if (!keep)
        for (int j = l; j < M; j += WG) ancestor[j] = draw_ancestor(q, scheme, j, step, k0, k1);
}

// The estimate (slamcore.scheduler.weighted_mean_pose) without moving the particles: stage 1 of the sums of
// pose_terms and w = exp(lw - top), top = stats[0] (lw_max_partial and lw_finish first); out[5g..5g+4]. The host
// adds the groups' partials (a few kB at most).
__kernel void estimate_partial(__global const float *pose, __global const float *lw, __global const float *stats,
                               __global float *out) {
    __local float group_f[5 * WG];
    int l = get_local_id(0), g = get_group_id(0), stride = get_global_size(0);
    Kahan s[5];
    for (int i = 0; i < 5; ++i) s[i] = kahan(0.0f);
    for (int m = get_global_id(0); m < M; m += stride) {
        float w = weight_terms(lw[m], stats[0]).x;
        float4 t = pose_terms(w, AT(pose, 0), AT(pose, 1), AT(pose, 2));
        float v[5] = {t.x, t.y, t.z, t.w, w};
        for (int i = 0; i < 5; ++i) s[i] = kahan_add(s[i], v[i]);
    }
    for (int i = 0; i < 5; ++i) group_f[i * WG + l] = s[i].s;
    GROUP_SUMS(group_f, l, 5);
    if (l == 0)
        for (int i = 0; i < 5; ++i) out[5 * g + i] = group_f[i * WG];
}

// The particle summary (slamcore.pose_estimate.ParticleSummary) without moving the particles, stage 1: a group's
// SUMMARY_SUMS weighted moments about particle 0's pose (w = exp(lw - top), top = stats[0]: lw_max_partial and
// lw_finish first), the box of the poses about it (min and max of ex, ey, eth), its non-finite log weights and
// poses, and its highest log weight's particle (the first of equal ones, as numpy's argmax). out[SUMMARY_OUT g ..]:
// the sums, the three minima, the three maxima, the count, the highest log weight and its particle (int32 bits);
// after the groups', the
// reference pose. The host folds the groups (slamcore.device.summary_of_partials).
__kernel void summary_partial(__global const float *pose, __global const float *lw, __global const float *stats,
                              __global float *out) {
    __local float group_f[SUMMARY_SUMS * WG];
    __local float box[7 * WG];  // -min(ex, ey, eth), max(ex, ey, eth), the count (SUMMARY_FOLD)
    __local float top_lw[WG];
    __local int top_m[WG];
    int l = get_local_id(0), g = get_group_id(0), stride = get_global_size(0);
    const float rx = pose[0], ry = pose[M], rth = pose[2 * M];
    Kahan s[SUMMARY_SUMS];
    for (int i = 0; i < SUMMARY_SUMS; ++i) s[i] = kahan(0.0f);
    float lo[3] = {POS_INF, POS_INF, POS_INF}, hi[3] = {NEG_INF, NEG_INF, NEG_INF}, bad = 0.0f, best = NEG_INF;
    int arg = M;
    for (int m = get_global_id(0); m < M; m += stride)
        SUMMARY_ADD(s, lo, hi, bad, best, arg, m, AT(pose, 0), AT(pose, 1), AT(pose, 2), lw[m], stats[0], rx, ry,
                    rth);
    SUMMARY_FOLD(group_f, box, top_lw, top_m, s, lo, hi, bad, best, arg, l);
    if (l > 0) return;
    if (g == 0) {
        __global float *r = out + SUMMARY_OUT * get_num_groups(0);
        r[0] = rx; r[1] = ry; r[2] = rth;
    }
    SUMMARY_STORE(out, SUMMARY_OUT * g, group_f, box, top_lw, top_m);
}
