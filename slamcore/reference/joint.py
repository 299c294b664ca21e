"""Joint compatibility of a step's ambiguous observations (filter.association.joint), 2-D range-bearing path.

One particle's observations of a step share its uncertain pose, so their innovations are correlated through it:
the joint innovation covariance is J R J^T + blockdiag(H_m Sigma_j H_m^T + Q), J the stacked H_s. Choosing each
observation's slot on its own ignores that; two observations of two close trees can each prefer the same tree,
or a pair that only the shared pose offset tells apart. Here the observations with two slots above p0 (at most
`AMBIGUOUS` a particle, those with the smallest gap between their two best slots) try both of those slots, the
others keep the one-to-one assignment made before, and each particle takes the hypothesis with the highest
joint log-likelihood (log p0 for each new landmark), the assignment made before winning ties. Hypotheses that
give one slot to two observations are out. The joint density is the chain rule's product of each matched
observation's density given the earlier ones, Kalman-folded into the pose Gaussian at pose_pred's linearisation
(exact for the linearised model, and defined when R is singular).
"""

from __future__ import annotations

import numpy as np

from slamcore.backend import FilterSpec
from slamcore.models.motion import wrap_angle
from slamcore.reference.linalg import inv_sym2, loglik2, quad2, sym2, sym3
from slamcore.state import ParticleSet

AMBIGUOUS = 3  # observations re-decided a particle: 2^3 hypotheses besides the one made before


def decide(spec: FilterSpec, st: ParticleSet, z: np.ndarray, ll: np.ndarray, assoc: np.ndarray) -> None:
    """Replace, in place, each particle's assignment `assoc` (M, K) by its jointly most likely hypothesis, from
    the per-observation log-likelihoods `ll` (M, K, n) (-inf where a slot is not allowed)."""
    M, K, n = ll.shape
    if K < 2 or n < 2:
        return
    log_p0 = np.log(spec.new_landmark_p)
    top2 = np.argpartition(-ll, 1, axis=2)[:, :, :2]  # (M, K, 2): best, second
    l2 = np.take_along_axis(ll, top2, 2)
    swap = l2[..., 1] > l2[..., 0]
    top2[swap], l2[swap] = top2[swap][:, ::-1], l2[swap][:, ::-1]
    gap = np.where(l2[..., 1] >= log_p0, l2[..., 0] - l2[..., 1], np.inf)
    some = np.isfinite(gap).any(1)
    if not some.any():
        return
    rows = np.nonzero(some)[0]  # the particles with an ambiguous observation
    pick = np.argsort(gap[rows], axis=1, kind="stable")[:, :AMBIGUOUS]  # (R, B)
    B = pick.shape[1]
    valid = np.isfinite(np.take_along_axis(gap[rows], pick, 1))
    bits = (np.arange(2 ** B)[:, None] >> np.arange(B)) & 1  # (H-1, B)
    hyp = np.repeat(assoc[rows, None, :], 2 ** B + 1, 1)  # (R, H, K); hypothesis 0: the assignment made before
    for b in range(B):
        k = pick[:, b]
        choice = top2[rows, k][:, bits[:, b]]  # (R, H-1)
        cur = hyp[np.arange(rows.size), 1:, k]
        hyp[np.arange(rows.size), 1:, k] = np.where(valid[:, b:b + 1], choice, cur)
    score = joint_loglik(spec, st, z, hyp, rows) + log_p0 * (hyp < 0).sum(2)
    s = np.sort(np.where(hyp >= 0, hyp, -1 - np.arange(K)), axis=2)
    score[(s[..., 1:] == s[..., :-1]).any(2)] = -np.inf  # a slot given twice
    assoc[rows] = hyp[np.arange(rows.size), score.argmax(1)]


def joint_loglik(spec: FilterSpec, st: ParticleSet, z: np.ndarray, hyp: np.ndarray, rows: np.ndarray
                 ) -> np.ndarray:
    """log p(matched z of each hypothesis) (R, H) for assignments hyp (R, H, K) of the particles `rows`, the
    matched observations jointly Gaussian through the shared pose N(pose_pred, pose_cov), linearised at
    pose_pred."""
    meas = spec.measurement
    q0, q1 = np.diag(meas.Q)
    M, H, K = hyp.shape
    pp = st["pose_pred"][rows, None, :]
    P = [np.repeat(c[rows, None], H, 1) for c in sym3(st["pose_cov"])]
    d = [np.zeros((M, H)) for _ in range(3)]  # the folded pose mean minus pose_pred
    total = np.zeros((M, H))
    rows = rows[:, None]
    for k in range(K):
        slot = hyp[:, :, k]
        on = slot >= 0
        if not on.any():
            continue
        j = np.where(on, slot, 0)
        lm, C = st["lm_mean"][rows, j], sym2(st["lm_cov"][rows, j])
        zr, zb, Hm, Hs = meas.terms(pp[..., 0], pp[..., 1], pp[..., 2], lm[..., 0], lm[..., 1])
        Qj = quad2(Hm, C)
        h0, h1, h2, h3, h4, h5 = Hs
        xx, xy, xt, yy, yt, tt = P
        a = (xx * h0 + xy * h1 + xt * h2, xy * h0 + yy * h1 + yt * h2, xt * h0 + yt * h1 + tt * h2)  # P H_s^T
        b = (xx * h3 + xy * h4 + xt * h5, xy * h3 + yy * h4 + yt * h5, xt * h3 + yt * h4 + tt * h5)
        S = (h0 * a[0] + h1 * a[1] + h2 * a[2] + Qj[0] + q0, h0 * b[0] + h1 * b[1] + h2 * b[2] + Qj[1],
             h3 * b[0] + h4 * b[1] + h5 * b[2] + Qj[2] + q1)
        n0 = z[k, 0] - zr - (h0 * d[0] + h1 * d[1] + h2 * d[2])
        n1 = wrap_angle(z[k, 1] - zb) - (h3 * d[0] + h4 * d[1] + h5 * d[2])
        total += np.where(on, loglik2(n0, n1, S), 0.0)
        (i00, i01, i11), _ = inv_sym2(S)
        g = [(a[i] * i00 + b[i] * i01, a[i] * i01 + b[i] * i11) for i in range(3)]  # gain rows
        for i in range(3):
            d[i] = np.where(on, d[i] + g[i][0] * n0 + g[i][1] * n1, d[i])
        upd = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
        P = [np.where(on, P[u] - (g[r][0] * a[c] + g[r][1] * b[c]), P[u]) for u, (r, c) in enumerate(upd)]
    return total

