"""FB2 in float64 (see slamcore.blocks.proposal).

The information-form update of fastslam2-math.md, Sigma' = (H_s^T Q_j^-1 H_s + Sigma^-1)^-1 and
mu' = mu + Sigma' H_s^T Q_j^-1 nu, is computed in its equivalent gain form (matrix inversion lemma):
S = H_s Sigma H_s^T + Q_j, K = Sigma H_s^T S^-1, mu' = mu + K nu, Sigma' = Sigma - K S K^T. It needs only a 2x2
inverse and stays defined when R is singular (one noisy wheel reading gives a rank-2 R). Each observation's
predictive density N(nu; 0, S) under the Gaussian folded so far is the sequential factor of the step's
importance weight, added to log_weight here under `filter.weights: joint` (docs/architecture.md, "The importance
weight"). Sigma' is symmetric by construction (only its upper triangle is computed); the sampler's jittered
Cholesky (linalg.chol3) keeps a draw bounded should rounding make it slightly indefinite.
"""

from __future__ import annotations

import numpy as np

from slamcore import rng
from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.models.motion import wrap_angle
from slamcore.reference.linalg import chol3, inv_sym2, loglik2, quad2, sym2, sym3
from slamcore.state import ParticleSet


def run(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    M, K = st.M, inp.K
    assoc = st["assoc"]
    if K == 0 or not (assoc >= 0).any():
        return {}
    meas = spec.measurement
    q0, q1 = np.diag(meas.Q)
    pred = st["pose_pred"]
    mu = [pred[:, 0].copy(), pred[:, 1].copy(), pred[:, 2].copy()]
    Sig = [c.copy() for c in sym3(st["pose_cov"])]
    z = np.asarray(inp.z, dtype=np.float64)
    log_weight, joint = st["log_weight"], spec.weights == "joint"
    for k in range(K):
        sel = assoc[:, k] >= 0
        everyone = bool(sel.all())
        idx = slice(None) if everyone else np.nonzero(sel)[0]
        if not everyone and idx.size == 0:
            continue
        slot = assoc[idx, k]
        rows = np.arange(M) if everyone else idx
        lm = st["lm_mean"][rows, slot]
        Sj = sym2(st["lm_cov"][rows, slot])
        x, y, t = (c[idx] for c in mu)
        P = [c[idx] for c in Sig]
        zr, zb, Hm, Hs = meas.terms(x, y, t, lm[:, 0], lm[:, 1])
        Qj = quad2(Hm, Sj)
        Qj = (Qj[0] + q0, Qj[1], Qj[2] + q1)
        xx, xy, xt, yy, yt, tt = P
        h0, h1, h2, h3, h4, h5 = Hs
        # Sigma H_s^T, rows x, y, theta
        a0, b0 = xx * h0 + xy * h1 + xt * h2, xx * h3 + xy * h4 + xt * h5
        a1, b1 = xy * h0 + yy * h1 + yt * h2, xy * h3 + yy * h4 + yt * h5
        a2, b2 = xt * h0 + yt * h1 + tt * h2, xt * h3 + yt * h4 + tt * h5
        S = (h0 * a0 + h1 * a1 + h2 * a2 + Qj[0], h0 * b0 + h1 * b1 + h2 * b2 + Qj[1],
             h3 * b0 + h4 * b1 + h5 * b2 + Qj[2])
        n0, n1 = z[k, 0] - zr, wrap_angle(z[k, 1] - zb)
        if joint:
            log_weight[idx] += loglik2(n0, n1, S)
        (i00, i01, i11), _ = inv_sym2(S)
        k0 = (a0 * i00 + b0 * i01, a0 * i01 + b0 * i11)
        k1 = (a1 * i00 + b1 * i01, a1 * i01 + b1 * i11)
        k2 = (a2 * i00 + b2 * i01, a2 * i01 + b2 * i11)
        new_mu = (x + k0[0] * n0 + k0[1] * n1, y + k1[0] * n0 + k1[1] * n1, wrap_angle(t + k2[0] * n0 + k2[1] * n1))
        # Sigma - K S K^T = Sigma - K (Sigma H_s^T)^T
        new_sig = (xx - (k0[0] * a0 + k0[1] * b0), xy - (k0[0] * a1 + k0[1] * b1), xt - (k0[0] * a2 + k0[1] * b2),
                   yy - (k1[0] * a1 + k1[1] * b1), yt - (k1[0] * a2 + k1[1] * b2), tt - (k2[0] * a2 + k2[1] * b2))
        for i in range(3):
            mu[i][idx] = new_mu[i]
        for i in range(6):
            Sig[i][idx] = new_sig[i]
    sample(spec, st, inp, mu, Sig)
    return {}


def sample(spec: FilterSpec, st: ParticleSet, inp: StepInputs, mu: list, Sig: list) -> None:
    """Each particle with a match draws its pose from N(mu, Sig) (components) with FB2's normals; the others keep
    FB1's sample."""
    matched = (st["assoc"] >= 0).any(1)
    n = rng.normals(spec.seed, inp.step, "FB2", st.index)
    l00, l10, l11, l20, l21, l22 = chol3(Sig)
    sx = mu[0] + l00 * n[:, 0]
    sy = mu[1] + l10 * n[:, 0] + l11 * n[:, 1]
    st_ = wrap_angle(mu[2] + l20 * n[:, 0] + l21 * n[:, 1] + l22 * n[:, 2])
    pose = st["pose"]
    pose[:, 0] = np.where(matched, sx, pose[:, 0])
    pose[:, 1] = np.where(matched, sy, pose[:, 1])
    pose[:, 2] = np.where(matched, st_, pose[:, 2])
