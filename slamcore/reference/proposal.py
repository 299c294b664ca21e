"""FB2 in float64 (see slamcore.blocks.proposal).

The information-form update of fastslam2-math.md, Sigma' = (H_s^T Q_j^-1 H_s + Sigma^-1)^-1 and
mu' = mu + Sigma' H_s^T Q_j^-1 nu, is computed in its equivalent gain form (matrix inversion lemma):
K = Sigma H_s^T (H_s Sigma H_s^T + Q_j)^-1, mu' = mu + K nu, Sigma' = (I - K H_s) Sigma (I - K H_s)^T + K Q_j K^T.
It needs only a 2x2 inverse, stays defined when R is singular, and keeps Sigma' symmetric positive semi-definite.
"""

from __future__ import annotations

import numpy as np

from slamcore import rng
from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.models.motion import wrap_angle
from slamcore.reference.linalg import chol3, inv2, quad, symmetrize
from slamcore.state import ParticleSet


def run(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    M, K = st.M, inp.K
    assoc = st["assoc"]
    if K == 0 or not (assoc >= 0).any():
        return {}
    mu = st["pose_pred"].copy()
    Sig = st["pose_cov"].copy()
    Q = spec.measurement.Q
    z = np.asarray(inp.z, dtype=np.float64)
    I3 = np.eye(3)
    for k in range(K):
        idx = np.nonzero(assoc[:, k] >= 0)[0]
        if idx.size == 0:
            continue
        slot = assoc[idx, k]
        Sj = st["lm_cov"][idx, slot]
        z_hat, Hs, Hm = spec.measurement.jacobians(mu[idx], st["lm_mean"][idx, slot])
        P = Sig[idx]
        PHt = P @ np.swapaxes(Hs, -1, -2)  # (n, 3, 2)
        Qj = quad(Hm, Sj) + Q
        S = Hs @ PHt + Qj
        Si, _ = inv2(S)
        Kg = PHt @ Si
        nu = z[k] - z_hat
        nu[:, 1] = wrap_angle(nu[:, 1])
        mu[idx] += np.einsum("nij,nj->ni", Kg, nu)
        mu[idx, 2] = wrap_angle(mu[idx, 2])
        A = I3 - Kg @ Hs
        Sig[idx] = symmetrize(quad(A, P) + quad(Kg, Qj))
    matched = (assoc >= 0).any(1)
    n = rng.normals(spec.seed, inp.step, "FB2", np.arange(M, dtype=np.uint32))[:, :3]
    sample = mu + np.einsum("mij,mj->mi", chol3(Sig), n)
    sample[:, 2] = wrap_angle(sample[:, 2])
    st["pose"] = np.where(matched[:, None], sample, st["pose"])
    return {}
