// FB5 resampling (slamcore/reference/resample.py): one shader, one entry per stage, picked by STAGE (#define).
// Weights: strided sums in shared memory (WG invocations a group; one group combines the partials) give max(lw),
// sum exp(lw - max) and sum exp(2 (lw - max)); normalisation and N_eff stay on the GPU. Ancestors: the normalised
// weights scanned in double precision (GLSL 4.0 has doubles, not 64-bit integers), positions (j + u) / M times
// the total compared with the cumulative sums (numpy's searchsorted, side right).

layout(std430, binding = 0) buffer LogWeight { float lw[]; };
layout(std430, binding = 1) buffer Partials { float part[]; };
layout(std430, binding = 2) buffer Stats { float stats[]; };
layout(std430, binding = 3) buffer Q { double q[]; };
layout(std430, binding = 4) buffer Tot { double tot[]; };
layout(std430, binding = 5) buffer Ancestor { int ancestor[]; };
layout(std430, binding = 6) buffer Q2 { double q2[]; };
layout(std430, binding = 7) readonly buffer Pose { float pose[]; };
uniform int n;
uniform int groups;
uniform int sums;
uniform uint step;
uniform uint k0;
uniform uint k1;
uniform int scheme;
uniform float fill_value;
uniform float neff_min;  // a pipelined step decides here: N_eff (stats[4]) >= neff_min keeps every particle

#define KEEP(i) (stats[4] >= neff_min)

shared float b1[WG];
shared float b2[WG];
shared double bd[WG];
shared float be[5][WG];

float kahan_add(float s, float x, inout float c) {
    float y = x - c, t = s + y;
    c = (t - s) - y;
    return t;
}

int upper_bound(int which, int count, double p) {  // first index whose cumulative sum exceeds p, at most count - 1
    int lo = 0, hi = count;
    while (lo < hi) {
        int mid = (lo + hi) >> 1;
        double v = which == 0 ? q[mid] : q2[mid];
        if (v <= p) lo = mid + 1; else hi = mid;
    }
    return min(lo, count - 1);
}

// inclusive scan of the work group's bd[0..WG) in place (Hillis-Steele); every invocation of the group calls it
void group_scan(int l) {
    for (int s = 1; s < WG; s <<= 1) {
        double v = l >= s ? bd[l - s] : 0.0lf;
        barrier();
        bd[l] += v;
        barrier();
    }
}

double uniform_of(uint j) {
    return (double(philox(uvec4(j, 0u, 5u, step), k0, k1).x >> 9u) + 0.5) * 1.1920928955078125e-07;
}

void main() {
    int l = int(gl_LocalInvocationID.x), g = int(gl_WorkGroupID.x), i = int(gl_GlobalInvocationID.x);
    int stride = int(gl_NumWorkGroups.x) * WG;
#if STAGE == 0  // partial max
    float v = -1.0 / 0.0;
    for (int k = i; k < n; k += stride) v = max(v, lw[k]);
    b1[l] = v;
    barrier();
    for (int s = WG / 2; s > 0; s >>= 1) { if (l < s) b1[l] = max(b1[l], b1[l + s]); barrier(); }
    if (l == 0) part[g] = b1[0];
#elif STAGE == 1  // partial sums of exp(lw - top) and its square
    float top = stats[0], s1 = 0.0, s2 = 0.0, c1 = 0.0, c2 = 0.0;
    for (int k = i; k < n; k += stride) {
        float e = exp(lw[k] - top);
        s1 = kahan_add(s1, e, c1);
        s2 = kahan_add(s2, e * e, c2);
    }
    b1[l] = s1; b2[l] = s2;
    barrier();
    for (int s = WG / 2; s > 0; s >>= 1) { if (l < s) { b1[l] += b1[l + s]; b2[l] += b2[l + s]; } barrier(); }
    if (l == 0) { part[2 * g] = b1[0]; part[2 * g + 1] = b2[0]; }
#elif STAGE == 2  // one group: the totals; stats = (max, s1, s2, log-sum-exp, N_eff)
    float s1 = sums == 1 ? 0.0 : -1.0 / 0.0, s2 = 0.0, c1 = 0.0, c2 = 0.0;
    for (int k = l; k < groups; k += WG) {
        if (sums == 1) { s1 = kahan_add(s1, part[2 * k], c1); s2 = kahan_add(s2, part[2 * k + 1], c2); }
        else s1 = max(s1, part[k]);
    }
    b1[l] = s1; b2[l] = s2;
    barrier();
    for (int s = WG / 2; s > 0; s >>= 1) {
        if (l < s) { if (sums == 1) { b1[l] += b1[l + s]; b2[l] += b2[l + s]; } else b1[l] = max(b1[l], b1[l + s]); }
        barrier();
    }
    if (l == 0) {
        if (sums == 0) stats[0] = b1[0];
        else { stats[1] = b1[0]; stats[2] = b2[0]; stats[3] = stats[0] + log(b1[0]); stats[4] = b1[0] * b1[0] / b2[0]; }
    }
#elif STAGE == 3  // normalise; the weight for the scan; ancestor = own index
    if (i < M) {
        float v = lw[i] - stats[3];
        lw[i] = v;
        q[i] = double(exp(v));
        ancestor[i] = i;
    }
#elif STAGE == 4  // inclusive scan of q (q2 with sums == 1) in groups; tot[g] = the group's total
    bd[l] = i < n ? (sums == 1 ? q2[i] : q[i]) : 0.0lf;
    barrier();
    group_scan(l);
    if (i < n) { if (sums == 1) q2[i] = bd[l]; else q[i] = bd[l]; }
    if (l == WG - 1) tot[g] = bd[l];
#elif STAGE == 5  // one group: exclusive scan of the group totals
    double carry = 0.0lf;
    for (int base = 0; base < groups; base += WG) {
        int k = base + l;
        double own = k < groups ? tot[k] : 0.0lf;
        bd[l] = own;
        barrier();
        group_scan(l);
        if (k < groups) tot[k] = carry + bd[l] - own;
        double last = bd[WG - 1];
        barrier();
        carry += last;
    }
#elif STAGE == 6  // add the group offsets
    if (i < n) { if (sums == 1) q2[i] += tot[g]; else q[i] += tot[g]; }
#elif STAGE == 7  // ancestors: 0 systematic, 1 stratified, 2 multinomial
    if (i < M && KEEP(i)) ancestor[i] = i;
    else if (i < M) {
        double T = q[M - 1], u = uniform_of(scheme == 0 ? 0u : uint(i));
        double p = scheme == 2 ? u * T : (double(i) + u) / double(M) * T;
        ancestor[i] = upper_bound(0, M, p);
    }
#elif STAGE == 8  // residual, part 1: copies floor(M w_i) to q2, residuals M w_i - copies in place
    if (i < M) {
        double mw = double(M) * q[i], c = floor(mw);
        q[i] = mw - c;
        q2[i] = c;
    }
#elif STAGE == 9  // residual, part 2: q2 = scanned copies, q = scanned residuals
    if (i < M && KEEP(i)) ancestor[i] = i;
    else if (i < M) {
        double C = q2[M - 1];
        if (double(i) < C) ancestor[i] = upper_bound(1, M, double(i));
        else ancestor[i] = upper_bound(0, M, uniform_of(uint(int(double(i) - C))) * q[M - 1]);
    }
#elif STAGE == 10  // log weights after resampling: -log M
    if (i < M && !KEEP(i)) lw[i] = fill_value;
#elif STAGE == 11  // the estimate (slamcore.scheduler.weighted_mean_pose): partial sums of w x, w y, w sin(theta),
    // w cos(theta) and w with w = exp(lw - max), max in stats[0]; part[5g..5g+4]; the host adds the groups'
    float top = stats[0], acc[5] = float[5](0.0, 0.0, 0.0, 0.0, 0.0), c[5] = float[5](0.0, 0.0, 0.0, 0.0, 0.0);
    for (int m = i; m < M; m += stride) {
        float w = exp(lw[m] - top), t = AT(pose, 2);
        float v[5] = float[5](w * AT(pose, 0), w * AT(pose, 1), w * sin(t), w * cos(t), w);
        for (int k = 0; k < 5; ++k) acc[k] = kahan_add(acc[k], v[k], c[k]);
    }
    for (int k = 0; k < 5; ++k) be[k][l] = acc[k];
    barrier();
    for (int s = WG / 2; s > 0; s >>= 1) {
        if (l < s) for (int k = 0; k < 5; ++k) be[k][l] += be[k][l + s];
        barrier();
    }
    if (l == 0) for (int k = 0; k < 5; ++k) part[5 * g + k] = be[k][0];
#endif
}
