// FB5 resampling (slamcore.blocks.resample; reference slamcore/reference/resample.py).
//
// Weights: two-stage reductions (WG work-items a group, each summing a strided run with Kahan compensation, then a
// tree in local memory; one group combines the partials) give max(lw), sum exp(lw - max) and
// sum exp(2 (lw - max)); normalisation and N_eff = s1^2 / s2 follow on the device, and only N_eff goes to the host.
// Ancestors: the normalised weights quantised to integers q_i = round(w_i 2^40) and scanned exactly in 64-bit
// integers, so the cumulative distribution does not depend on the order of additions (every device agrees) and
// its rounding (2^-40) is far below float32's. A position p = (j + u) / M becomes floor((j + u) T / M) on the
// integer scale T = sum q_i; the ancestor is the number of cumulative sums <= p (numpy's searchsorted, side right).

#define WG 256

inline float kahan_add(float s, float x, float *c) {
    float y = x - *c, t = s + y;
    *c = (t - s) - y;
    return t;
}

// stage 1 of max(lw): out[g] = max over the group's strided share
__kernel void lw_max_partial(__global const float *lw, __global float *out, const int n) {
    __local float buf[WG];
    int l = get_local_id(0), g = get_group_id(0), stride = get_global_size(0);
    float v = -INFINITY;
    for (int i = get_global_id(0); i < n; i += stride) v = fmax(v, lw[i]);
    buf[l] = v;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int s = WG / 2; s > 0; s >>= 1) {
        if (l < s) buf[l] = fmax(buf[l], buf[l + s]);
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (l == 0) out[g] = buf[0];
}

// stage 1 of the sums: out[2g] = sum exp(lw - top), out[2g + 1] = sum exp(2 (lw - top)); top = stats[0]
__kernel void lw_sums_partial(__global const float *lw, __global const float *stats, __global float *out,
                              const int n) {
    __local float b1[WG], b2[WG];
    int l = get_local_id(0), g = get_group_id(0), stride = get_global_size(0);
    float top = stats[0], s1 = 0.0f, s2 = 0.0f, c1 = 0.0f, c2 = 0.0f;
    for (int i = get_global_id(0); i < n; i += stride) {
        float e = exp(lw[i] - top);
        s1 = kahan_add(s1, e, &c1);
        s2 = kahan_add(s2, e * e, &c2);
    }
    b1[l] = s1; b2[l] = s2;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int s = WG / 2; s > 0; s >>= 1) {
        if (l < s) { b1[l] += b1[l + s]; b2[l] += b2[l + s]; }
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (l == 0) { out[2 * g] = b1[0]; out[2 * g + 1] = b2[0]; }
}

// stage 2 (one group): stats[0] = max of the partials; or, with sums, stats[1], stats[2] = the totals,
// stats[3] = log-sum-exp of lw, stats[4] = N_eff
__kernel void lw_finish(__global const float *part, __global float *stats, const int groups, const int sums) {
    __local float b1[WG], b2[WG];
    int l = get_local_id(0);
    float s1 = sums ? 0.0f : -INFINITY, s2 = 0.0f, c1 = 0.0f, c2 = 0.0f;
    for (int i = l; i < groups; i += WG) {
        if (sums) { s1 = kahan_add(s1, part[2 * i], &c1); s2 = kahan_add(s2, part[2 * i + 1], &c2); }
        else s1 = fmax(s1, part[i]);
    }
    b1[l] = s1; b2[l] = s2;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int s = WG / 2; s > 0; s >>= 1) {
        if (l < s) {
            if (sums) { b1[l] += b1[l + s]; b2[l] += b2[l + s]; }
            else b1[l] = fmax(b1[l], b1[l + s]);
        }
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (l == 0) {
        if (!sums) stats[0] = b1[0];
        else {
            stats[1] = b1[0]; stats[2] = b2[0];
            stats[3] = stats[0] + log(b1[0]);
            stats[4] = b1[0] * b1[0] / b2[0];
        }
    }
}

// lw -= log-sum-exp; the quantised weight; ancestor = own index (FB5 that does not resample)
__kernel void lw_normalize(__global float *lw, __global const float *stats, __global ulong *q,
                           __global int *ancestor) {
    int m = get_global_id(0);
    if (m >= M) return;
    float v = lw[m] - stats[3];
    lw[m] = v;
    q[m] = convert_ulong_rte(exp(v) * 1099511627776.0f);  // 2^40
    ancestor[m] = m;
}

// inclusive scan of a work-group's buf[0..WG) in place (Hillis-Steele); every work-item of the group calls it
inline void group_scan(__local ulong *buf, int l) {
    for (int s = 1; s < WG; s <<= 1) {
        ulong v = l >= s ? buf[l - s] : 0;
        barrier(CLK_LOCAL_MEM_FENCE);
        buf[l] += v;
        barrier(CLK_LOCAL_MEM_FENCE);
    }
}

// inclusive scan of a[0..n) in groups of WG; tot[g] = the group's total
__kernel void scan_groups(__global ulong *a, __global ulong *tot, const int n) {
    __local ulong buf[WG];
    int l = get_local_id(0), i = get_global_id(0);
    buf[l] = i < n ? a[i] : 0;
    barrier(CLK_LOCAL_MEM_FENCE);
    group_scan(buf, l);
    if (i < n) a[i] = buf[l];
    if (l == WG - 1) tot[get_group_id(0)] = buf[l];
}

// one group: exclusive scan of the group totals, in place
__kernel void scan_totals(__global ulong *tot, const int groups) {
    __local ulong buf[WG];
    int l = get_local_id(0);
    ulong carry = 0;
    for (int base = 0; base < groups; base += WG) {
        int i = base + l;
        ulong own = i < groups ? tot[i] : 0;
        buf[l] = own;
        barrier(CLK_LOCAL_MEM_FENCE);
        group_scan(buf, l);
        if (i < groups) tot[i] = carry + buf[l] - own;
        ulong last = buf[WG - 1];
        barrier(CLK_LOCAL_MEM_FENCE);
        carry += last;
    }
}

__kernel void scan_add(__global ulong *a, __global const ulong *tot, const int n) {
    int i = get_global_id(0);
    if (i < n) a[i] += tot[get_group_id(0)];
}

// the first index in cdf[0..n) whose value exceeds p, at most n - 1
inline int upper_bound(__global const ulong *cdf, int n, ulong p) {
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = (lo + hi) >> 1;
        if (cdf[mid] <= p) lo = mid + 1; else hi = mid;
    }
    return min(lo, n - 1);
}

// floor(frac * T) of a uniform's 24-bit fraction U / 2^24 (frac = u) without overflow
inline ulong scale_uniform(uint U, ulong T) {
    ulong hi = mul_hi((ulong)U, T), lo = (ulong)U * T;
    return (hi << 40) | (lo >> 24);
}

inline uint uniform_bits(uint j, uint step, uint k0, uint k1) {
    return ((philox((uint4)(j, 0u, 5u, step), k0, k1).x >> 9) << 1) | 1u;  // 2^24 u
}

// SCHEME 0 systematic, 1 stratified, 2 multinomial
// keep: a pipelined step decides on the device (stats[4] = N_eff >= neff_min: keep every particle, ancestor = own
// index) instead of reading N_eff back; neff_min = INFINITY always resamples
#define KEEP(j) if (stats[4] >= neff_min) { ancestor[j] = j; return; }

__kernel void ancestors(__global const ulong *cdf, __global int *ancestor, const uint step, const uint k0,
                        const uint k1, const int scheme, __global const float *stats, const float neff_min) {
    int j = get_global_id(0);
    if (j >= M) return;
    KEEP(j)
    ulong T = cdf[M - 1];
    uint U = uniform_bits(scheme == 0 ? 0u : (uint)j, step, k0, k1);
    ulong frac = scale_uniform(U, T);
    ulong p = scheme == 2 ? frac : ((ulong)j * T) / M + frac / M;
    ancestor[j] = upper_bound(cdf, M, p);
}

// residual resampling, part 1: copies c_i = floor(M q_i / T) and residuals M q_i - c_i T
__kernel void residual_split(__global const ulong *q, __global const ulong *cdf, __global ulong *copies,
                             __global ulong *resid) {
    int i = get_global_id(0);
    if (i >= M) return;
    ulong T = cdf[M - 1], mq = (ulong)M * q[i], c = mq / T;
    copies[i] = c;
    resid[i] = mq - c * T;
}

// part 2: output j < C (= the copies' total) is the copy of the particle whose copy range holds j; the rest draw
// from the residuals with the uniforms of counters 0, 1, ...
__kernel void residual_ancestors(__global const ulong *copies_cdf, __global const ulong *resid_cdf,
                                 __global int *ancestor, const uint step, const uint k0, const uint k1,
                                 __global const float *stats, const float neff_min) {
    int j = get_global_id(0);
    if (j >= M) return;
    KEEP(j)
    ulong C = copies_cdf[M - 1];
    if ((ulong)j < C) { ancestor[j] = upper_bound(copies_cdf, M, (ulong)j); return; }
    uint U = uniform_bits((uint)(j - C), step, k0, k1);
    ancestor[j] = upper_bound(resid_cdf, M, scale_uniform(U, resid_cdf[M - 1]));
}

// every persistent field but log_weight at once (one launch instead of one a field): dst(r, m) = src(r, ancestor[m])
#define GATHER(s, d, R) for (int r = 0; r < (R); ++r) d[r * M + m] = s[r * M + a];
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
    int a = ancestor[m];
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

// The estimate (slamcore.scheduler.weighted_mean_pose) without moving the particles: stage 1 of the sums
// w x, w y, w sin(theta), w cos(theta) and w, with w = exp(lw - top) and top = stats[0] (lw_max_partial and
// lw_finish first); out[5g..5g+4]. The host adds the groups' partials (a few kB at most).
__kernel void estimate_partial(__global const float *pose, __global const float *lw, __global const float *stats,
                               __global float *out) {
    __local float b[5][WG];
    int l = get_local_id(0), g = get_group_id(0), stride = get_global_size(0);
    float top = stats[0], s[5] = {0.0f, 0.0f, 0.0f, 0.0f, 0.0f}, c[5] = {0.0f, 0.0f, 0.0f, 0.0f, 0.0f};
    for (int m = get_global_id(0); m < M; m += stride) {
        float w = exp(lw[m] - top), t = AT(pose, 2);
        float v[5] = {w * AT(pose, 0), w * AT(pose, 1), w * sin(t), w * cos(t), w};
        for (int i = 0; i < 5; ++i) s[i] = kahan_add(s[i], v[i], &c[i]);
    }
    for (int i = 0; i < 5; ++i) b[i][l] = s[i];
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int h = WG / 2; h > 0; h >>= 1) {
        if (l < h)
            for (int i = 0; i < 5; ++i) b[i][l] += b[i][l + h];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (l == 0)
        for (int i = 0; i < 5; ++i) out[5 * g + i] = b[i][0];
}
