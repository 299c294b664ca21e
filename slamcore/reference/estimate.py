"""FB3 in float64 (see slamcore.blocks.estimate)."""

from __future__ import annotations

import numpy as np

from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.models.motion import wrap_angle
from slamcore.reference.linalg import inv2, mahalanobis_loglik, quad, symmetrize
from slamcore.state import FREE, NEW, ParticleSet


def run(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    M, K = st.M, inp.K
    meas = spec.measurement
    assoc = st["assoc"]
    lm_mean, lm_cov = st["lm_mean"], st["lm_cov"]
    hit = np.zeros(st["lm_id"].shape, bool)
    if K:
        m_idx, k_idx = np.nonzero(assoc >= 0)
        if m_idx.size:
            slot = assoc[m_idx, k_idx]
            z = np.asarray(inp.z, dtype=np.float64)[k_idx]
            mu, P = lm_mean[m_idx, slot], lm_cov[m_idx, slot]
            # weight at the predicted pose
            z_p, Hs_p, Hm_p = meas.jacobians(st["pose_pred"][m_idx], mu)
            Lw = quad(Hs_p, st["pose_cov"][m_idx]) + quad(Hm_p, P) + meas.Q
            nu_p = z - z_p
            nu_p[:, 1] = wrap_angle(nu_p[:, 1])
            ll = mahalanobis_loglik(nu_p, Lw)
            st["log_weight"] = st["log_weight"] + np.bincount(m_idx, ll, minlength=M)
            # EKF update at the sampled pose, Joseph form
            z_hat, _, Hm = meas.jacobians(st["pose"][m_idx], mu)
            PHt = P @ np.swapaxes(Hm, -1, -2)
            Si, _ = inv2(Hm @ PHt + meas.Q)
            Kg = PHt @ Si
            nu = z - z_hat
            nu[:, 1] = wrap_angle(nu[:, 1])
            A = np.eye(meas.dim) - Kg @ Hm
            lm_mean[m_idx, slot] = mu + np.einsum("nij,nj->ni", Kg, nu)
            lm_cov[m_idx, slot] = symmetrize(quad(A, P) + quad(Kg, meas.Q))
            hit[m_idx, slot] = True
        if spec.association == "ml":
            n_new = (assoc == NEW).sum(1)
            st["log_weight"] = st["log_weight"] + n_new * np.log(spec.new_landmark_p)
    occupied = st["lm_id"] != FREE
    visible = occupied & meas.in_view(meas.predict(st["pose"][:, None, :], lm_mean))
    exist = st["lm_exist"]
    exist += hit
    exist -= visible & ~hit
    gone = occupied & (exist < 0)
    st["lm_id"][gone] = FREE
    exist[gone] = 0
    st["lm_count"] = (occupied & ~gone).sum(1)
    return {"removed": int(gone.sum())}
