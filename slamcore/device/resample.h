// FB5 resampling (slamcore/reference/resample.py), for OpenCL and both GLSL modes: the per-particle and
// per-element math of the weights' statistics, their quantisation, the ancestors' positions and search, residual
// resampling's split, the estimate's terms and, where the API has work-group memory (WG defined), the work-group's
// reductions and scan. Each backend keeps its dispatch: which stage runs where, the strided loops over the
// particles, how partial results reach one place (work-group trees in OpenCL and GL compute, the 2 x 2 pyramid
// and a Hillis-Steele pass a step in fragment mode) and how the cumulative sums are read (CDF, below).
//
// Weights: top = max(lw), s1 = sum exp(lw - top) and s2 = sum exp(2 (lw - top)) give the log-sum-exp top + log s1
// and N_eff = s1^2 / s2. Ancestors: the normalised weights quantised to integers q_i = round(w_i 2^40) and scanned
// exactly in 64-bit integers (U64: ulong in OpenCL C, uvec2 in GLSL, prelude.*.h), so that the cumulative
// distribution does not depend on the order of additions (every device agrees) and its rounding (2^-40) is far
// below float32's. A position p = (j + u) / M becomes floor((j + u) T / M) on the integer scale T = sum q_i; the
// ancestor is the number of cumulative sums <= p (numpy's searchsorted, side right).
//
// The ancestors' search is there where a backend has defined, before including this file, how a body reads
// cumulative sums: CDF(name), the declaration of one as a parameter (with its comma), and CDF_AT(name, i), its
// entry i (a U64). A call passes the backend's handle (a global pointer, a buffer's number, a sampler) there.

DEFSTRUCT(Kahan) { float s; float c; };  // a compensated sum and its compensation

FN Kahan kahan(float s) {
    Kahan k;
    k.s = s;
    k.c = 0.0f;
    return k;
}

FN Kahan kahan_add(Kahan k, float x) {
    float y = x - k.c, t = k.s + y;
    k.c = (t - k.s) - y;
    k.s = t;
    return k;
}

// a particle's terms of s1 and s2: e = exp(lw - top) and e^2
FN V2 weight_terms(float lw, float top) {
    float e = exp(lw - top);
    return MAKE2(e, e * e);
}

FN float log_sum_exp(float top, float s1) { return top + log(s1); }

FN float neff_of(float s1, float s2) { return s1 * s1 / s2; }

// the quantised weight round(w 2^40) (half to even) of a normalised log weight v: a float32 has 24 significant
// bits, so the product is exact
FN U64 quantise(float v) { return u64_rte(exp(v) * 1099511627776.0f); }

// 2^24 u for particle j's uniform u (counter j of block FB5, 5): the odd 24-bit integer of its fraction
FN uint uniform_bits(uint j, uint step, uint k0, uint k1) {
    return ((philox(MAKEU4(j, 0u, 5u, step), k0, k1).x >> 9u) << 1u) | 1u;
}

// floor(u T) of a uniform's bits U = 2^24 u, without overflow
FN U64 scale_uniform(uint U, U64 T) { return mul_shr(U, T, 24u); }

// particle j's position on the scale T: systematic and stratified floor(j T / M) + floor(floor(u T) / M),
// multinomial floor(u T)
FN U64 position(int scheme, uint j, U64 T, uint U) {
    U64 frac = scale_uniform(U, T), m = U64_OF(U32(M));
    return scheme == SCHEME_MULTINOMIAL ? frac : add64(div64(mul64(T, j), m), div64(frac, m));
}

#ifdef CDF
// the first index in cdf[0..M) whose value exceeds p, at most M - 1
FN int upper_bound(CDF(cdf) U64 p) {
    int lo = 0, hi = M;
    while (lo < hi) {
        int mid = (lo + hi) >> 1;
        if (le64(CDF_AT(cdf, mid), p)) lo = mid + 1;
        else hi = mid;
    }
    return min(lo, M - 1);
}

// particle j's ancestor (systematic, stratified or multinomial) from the weights' cumulative sums
FN int draw_ancestor(CDF(cdf) int scheme, int j, uint step, uint k0, uint k1) {
    uint U = uniform_bits(scheme == SCHEME_SYSTEMATIC ? 0u : U32(j), step, k0, k1);
    return upper_bound(cdf, position(scheme, U32(j), CDF_AT(cdf, M - 1), U));
}

// residual resampling, part 1, of a quantised weight q (T their total): copies c = floor(M q / T) (at most M) and
// the residual M q - c T
DEFSTRUCT(Split) { U64 copies; U64 resid; };

FN Split split_weight(U64 q, U64 T) {
    Split s;
    U64 mq = mul64(q, U32(M));
    s.copies = div64(mq, T);
    s.resid = sub64(mq, mul64(T, U64_LO(s.copies)));
    return s;
}

// part 2, output j: below C (the copies' total, at most M) a copy of the particle whose copy range holds j; the
// rest draw from the residuals with the uniforms of counters 0, 1, ...
FN int residual_ancestor(CDF(copies) CDF(resid) int j, uint step, uint k0, uint k1) {
    uint C = U64_LO(CDF_AT(copies, M - 1));
    if (U32(j) < C) return upper_bound(copies, U64_OF(U32(j)));
    return upper_bound(resid, scale_uniform(uniform_bits(U32(j) - C, step, k0, k1), CDF_AT(resid, M - 1)));
}

#endif

// the estimate's terms of a particle (slamcore.scheduler.weighted_mean_pose) with weight w: w (x, y, sin th, cos th)
FN V4 pose_terms(float w, float x, float y, float th) { return MAKE4(w * x, w * y, w * sin(th), w * cos(th)); }

// The particle summary (slamcore.pose_estimate.ParticleSummary): a particle's pose e = (ex, ey, eth) about the
// reference pose r (particle 0's; eth wrapped), and its weighted moments w (1, ex, ey, eth, ex ex, ex ey, ey ey,
// ex eth, ey eth, eth eth, sin th, cos th), SUMMARY_SUMS of them
#define SUMMARY_SUMS 12
#define SUMMARY_OUT (SUMMARY_SUMS + 9)  // the floats a work-group hands back (slamcore.device.SUMMARY_OUT)
FN V3 about(float x, float y, float th, float rx, float ry, float rth) {
    float d = th - rth;
    return MAKE3(x - rx, y - ry, ATAN2(sin(d), cos(d)));
}

#ifdef WG
// The APIs with work-groups (WG defined: OpenCL, compute mode). The trees and the scan run on an array of
// work-group memory (a __local array in OpenCL C, a shared one in GLSL): every work-item of a group runs them, with
// its local index l, in uniform control flow, after writing its entry. Macros, not functions: Intel's OpenCL CPU
// compiler runs a function holding barriers several times slower than the same code in the kernel (FB5's max
// reduction: 6x, docs/benchmarks.md "FB5 once").

// a work-item's share of s1 and s2: over lw[first], lw[first + stride], ... below n, Kahan-compensated (lw: a
// global pointer in OpenCL C, the storage buffer lw in GLSL)
FN V2 strided_weight_sums(GPTR(const float, lw) int first, int n, int stride, float top) {
    Kahan s1 = kahan(0.0f), s2 = kahan(0.0f);
    for (int i = first; i < n; i += stride) {
        V2 e = weight_terms(lw[i], top);
        s1 = kahan_add(s1, e.x);
        s2 = kahan_add(s2, e.y);
    }
    return MAKE2(s1.s, s2.s);
}

// a[0] = the max of a[0..WG)
#define GROUP_MAX(a, l) do { \
    BARRIER(); \
    for (int h_ = WG / 2; h_ > 0; h_ >>= 1) { \
        if ((l) < h_) a[l] = FMAX(a[l], a[(l) + h_]); \
        BARRIER(); \
    } \
} while (false)

// a[r WG] = the sum of row r, a[r WG .. (r + 1) WG), for each r < rows
#define GROUP_SUMS(a, l, rows) do { \
    BARRIER(); \
    for (int h_ = WG / 2; h_ > 0; h_ >>= 1) { \
        if ((l) < h_) \
            for (int r_ = 0; r_ < (rows); ++r_) a[r_ * WG + (l)] += a[r_ * WG + (l) + h_]; \
        BARRIER(); \
    } \
} while (false)

// the inclusive scan of the U64s a[0..WG) in place (Hillis-Steele)
#define GROUP_SCAN(a, l) do { \
    BARRIER(); \
    for (int h_ = 1; h_ < WG; h_ <<= 1) { \
        U64 v_ = (l) >= h_ ? a[(l) - h_] : U64_OF(0u); \
        BARRIER(); \
        a[l] = add64(a[l], v_); \
        BARRIER(); \
    } \
} while (false)

// The particle summary: one particle (px, py, pth; log weight v; w = exp(v - top)) into a work-item's Kahan sums
// s[SUMMARY_SUMS], box lo[3] / hi[3] of e = about(...), non-finite count bad and best (highest v, first particle
// m of equal ones, as it visits them in order), about the reference pose (rx, ry, rth)
#define SUMMARY_ADD(s, lo, hi, bad, best, arg, m, px, py, pth, v, top, rx, ry, rth) do { \
    if (!(ISFINITE(v) && ISFINITE(px) && ISFINITE(py) && ISFINITE(pth))) { bad += 1.0f; break; } \
    if ((v) > best) { best = (v); arg = (m); } \
    float w_ = weight_terms((v), (top)).x; \
    V3 e_ = about((px), (py), (pth), (rx), (ry), (rth)); \
    s[0] = kahan_add(s[0], w_); s[1] = kahan_add(s[1], w_ * e_.x); s[2] = kahan_add(s[2], w_ * e_.y); \
    s[3] = kahan_add(s[3], w_ * e_.z); s[4] = kahan_add(s[4], w_ * e_.x * e_.x); \
    s[5] = kahan_add(s[5], w_ * e_.x * e_.y); s[6] = kahan_add(s[6], w_ * e_.y * e_.y); \
    s[7] = kahan_add(s[7], w_ * e_.x * e_.z); s[8] = kahan_add(s[8], w_ * e_.y * e_.z); \
    s[9] = kahan_add(s[9], w_ * e_.z * e_.z); s[10] = kahan_add(s[10], w_ * sin(pth)); \
    s[11] = kahan_add(s[11], w_ * cos(pth)); \
    lo[0] = min(lo[0], e_.x); lo[1] = min(lo[1], e_.y); lo[2] = min(lo[2], e_.z); \
    hi[0] = max(hi[0], e_.x); hi[1] = max(hi[1], e_.y); hi[2] = max(hi[2], e_.z); \
} while (false)

// the summary's work-group fold: each work-item writes its entry l (sums[r WG + l] its SUMMARY_SUMS sums acc[r].s;
// box[i WG + l], i < 6, -lo and hi, folded by max; box[6 WG + l] the non-finite count, summed; top_lw[l] / top_m[l]
// its best, the higher, the lower particle of equal ones), then the trees run; entry 0 holds the group's
#define SUMMARY_FOLD(sums, box, top_lw, top_m, acc, lo, hi, bad, best, arg, l) do { \
    for (int r_ = 0; r_ < SUMMARY_SUMS; ++r_) sums[r_ * WG + (l)] = acc[r_].s; \
    for (int r_ = 0; r_ < 3; ++r_) { box[r_ * WG + (l)] = -lo[r_]; box[(3 + r_) * WG + (l)] = hi[r_]; } \
    box[6 * WG + (l)] = (bad); \
    top_lw[l] = (best); \
    top_m[l] = (arg); \
    GROUP_SUMS(sums, l, SUMMARY_SUMS); \
    for (int h_ = WG / 2; h_ > 0; h_ >>= 1) { \
        if ((l) < h_) { \
            for (int i_ = 0; i_ < 6; ++i_) box[i_ * WG + (l)] = FMAX(box[i_ * WG + (l)], box[i_ * WG + (l) + h_]); \
            box[6 * WG + (l)] += box[6 * WG + (l) + h_]; \
            if (top_lw[(l) + h_] > top_lw[l] || (top_lw[(l) + h_] == top_lw[l] && top_m[(l) + h_] < top_m[l])) { \
                top_lw[l] = top_lw[(l) + h_]; \
                top_m[l] = top_m[(l) + h_]; \
            } \
        } \
        BARRIER(); \
    } \
} while (false)

// the group's summary, after SUMMARY_FOLD, into out[o .. o + SUMMARY_OUT): the sums, the box's minima and maxima,
// the count, the best log weight and its particle (the int's bits)
#define SUMMARY_STORE(out, o, sums, box, top_lw, top_m) do { \
    for (int r_ = 0; r_ < SUMMARY_SUMS; ++r_) out[(o) + r_] = sums[r_ * WG]; \
    for (int r_ = 0; r_ < 3; ++r_) { \
        out[(o) + SUMMARY_SUMS + r_] = -box[r_ * WG]; \
        out[(o) + SUMMARY_SUMS + 3 + r_] = box[(3 + r_) * WG]; \
    } \
    out[(o) + SUMMARY_SUMS + 6] = box[6 * WG]; \
    out[(o) + SUMMARY_SUMS + 7] = top_lw[0]; \
    out[(o) + SUMMARY_SUMS + 8] = F32_BITS(top_m[0]); \
} while (false)
#endif
