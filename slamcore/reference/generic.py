"""Association, FB2 and FB3 in float64 for any measurement model, on batched small matrices.

The 2-D range-bearing model runs through the closed-form component modules beside this one (faster in numpy); every
other model (the camera's inverse-depth landmarks, D = 3) runs here. The equations are fastslam2-math.md's, written
once for a landmark of any dimension D with an anchor of dimension A, and a 2-D observation:

    z_hat, H_s, H_m = model.jacobians(pose, mu_j, anchor_j)
    L = H_s R H_s^T + H_m Sigma_j H_m^T + Q          (association, gating, FB3's weights: at the predicted pose)
    FB2: Q_j = H_m Sigma_j H_m^T + Q, S = H_s Sigma H_s^T + Q_j, K = Sigma H_s^T S^-1, mu += K nu,
         Sigma -= K S K^T, (weights: joint) log_weight += log N(nu; 0, S), one observation after another,
         relinearized at the updated mu; s ~ N(mu, Sigma)
    FB3: S = H_m Sigma_j H_m^T + Q at the sampled pose, K = Sigma_j H_m^T S^-1, Joseph-form update
(FB4 is one module for every model: slamcore/reference/initialize.py calls model.initialize(pose, z).)

A model provides `dim`, `anchor_dim`, `Q`, `jacobians(pose, lm, anchor)`, `wrap(nu)` (angle components of an
innovation), `initialize(pose, z)` and `sees(pose, lm, anchor)`. tests/test_generic_reference.py checks that this
path and the component path give the same results on range-bearing.
"""

from __future__ import annotations

import numpy as np

from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.models.motion import wrap_angle
from slamcore.reference.associate import associate_with
from slamcore.reference.estimate import penalize_new_and_count_existence
from slamcore.reference.linalg import LOG_2PI_SQ, sym3
from slamcore.reference.proposal import sample
from slamcore.reference.slots import gather, scatter
from slamcore.state import GATED, ParticleSet


def _t(A: np.ndarray) -> np.ndarray:
    return np.swapaxes(A, -1, -2)


def _sym(A: np.ndarray) -> np.ndarray:
    return 0.5 * (A + _t(A))


def inv2(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse and determinant of symmetric 2x2 stacks (..., 2, 2)."""
    a, b, d = S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]
    det = a * d - b * b
    inv = np.empty_like(S)
    inv[..., 0, 0], inv[..., 0, 1], inv[..., 1, 0], inv[..., 1, 1] = d / det, -b / det, -b / det, a / det
    return inv, det


def loglik(nu: np.ndarray, S: np.ndarray) -> np.ndarray:
    """log N(nu; 0, S) for innovations (..., 2)."""
    inv, det = inv2(S)
    maha = np.einsum("...i,...ij,...j->...", nu, inv, nu)
    return -0.5 * maha - 0.5 * (LOG_2PI_SQ + np.log(det))


def predicted(spec: FilterSpec, st: ParticleSet, slot: np.ndarray):
    """For every particle and slot in `slot` (M, J), at the predicted pose: z_hat (M, J, 2), L (M, J, 2, 2), and
    the gathered means (M, J, D), covariances (M, J, D, D) and anchors (M, J, A)."""
    meas = spec.measurement
    rows = np.arange(st.M)[:, None]
    mu, C, a = (gather(st[f], rows, slot) for f in ("lm_mean", "lm_cov", "lm_anchor"))
    z, Hs, Hm = meas.jacobians(st["pose_pred"][:, None, :], mu, a)
    L = Hs @ st["pose_cov"][:, None] @ _t(Hs) + Hm @ C @ _t(Hm) + meas.Q
    return z, _sym(L), mu, C, a


def innovations(spec: FilterSpec, z: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
    """z (K, 2) minus predictions (M, K, 2), angles wrapped by the model."""
    return spec.measurement.wrap(z[None] - z_hat)


def gate(spec: FilterSpec, st: ParticleSet, z: np.ndarray, assoc: np.ndarray) -> None:
    """Mark matched observations beyond the gate as GATED - slot (in place)."""
    matched = assoc >= 0
    if not matched.any():
        return
    slot = np.where(matched, assoc, 0)
    z_hat, L, *_ = predicted(spec, st, slot)
    nu = innovations(spec, z, z_hat)
    maha = np.einsum("...i,...ij,...j->...", nu, inv2(L)[0], nu)
    out = matched & (maha > spec.gate_chi2)
    assoc[out] = GATED - slot[out]


def associate(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    z = np.asarray(inp.z, dtype=np.float64)

    def likelihoods(n: int):
        z_hat, L, *_ = predicted(spec, st, np.broadcast_to(np.arange(n), (st.M, n)))
        return lambda k: loglik(spec.measurement.wrap(z[k] - z_hat), L)

    return associate_with(spec, st, inp, lambda assoc: gate(spec, st, z, assoc), likelihoods)


def proposal(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    K = inp.K
    assoc = st["assoc"]
    if K == 0 or not (assoc >= 0).any():
        return {}
    meas = spec.measurement
    z = np.asarray(inp.z, dtype=np.float64)
    mu = st["pose_pred"].copy()
    Sig = st["pose_cov"].copy()
    for k in range(K):
        idx = np.nonzero(assoc[:, k] >= 0)[0]
        if idx.size == 0:
            continue
        slot = assoc[idx, k]
        lm, C, a = (gather(st[f], idx, slot) for f in ("lm_mean", "lm_cov", "lm_anchor"))
        z_hat, Hs, Hm = meas.jacobians(mu[idx], lm, a)
        P = Sig[idx]
        PH = P @ _t(Hs)
        S = _sym(Hs @ PH + Hm @ C @ _t(Hm) + meas.Q)
        G = PH @ inv2(S)[0]
        nu = meas.wrap(z[k] - z_hat)
        if spec.weights == "joint":
            st["log_weight"][idx] += loglik(nu, S)
        mu[idx] = mu[idx] + np.einsum("...ij,...j->...i", G, nu)
        mu[idx, 2] = wrap_angle(mu[idx, 2])
        Sig[idx] = _sym(P - G @ _t(PH))
    sample(spec, st, inp, [mu[:, 0], mu[:, 1], mu[:, 2]], sym3(Sig))
    return {}


def estimate(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    K = inp.K
    meas = spec.measurement
    assoc = st["assoc"]
    hit = np.zeros(st["lm_id"].shape, bool)
    seen = np.zeros_like(hit)
    gated = assoc <= GATED
    if K and ((assoc >= 0) | gated).any():
        valid = assoc >= 0
        slot = np.where(valid, assoc, np.where(gated, GATED - assoc, 0))
        z = np.asarray(inp.z, dtype=np.float64)
        z_hat, L, mu, C, a = predicted(spec, st, slot)
        weighed = gated if spec.weights == "joint" else valid | gated
        if weighed.any():
            ll = loglik(innovations(spec, z, z_hat), L)
            if gated.any():
                ll = np.where(gated, -0.5 * spec.gate_chi2 - 0.5 * (LOG_2PI_SQ + np.log(inv2(L)[1])), ll)
            st["log_weight"] = st["log_weight"] + np.where(weighed, ll, 0.0).sum(1)
        m_idx, k_idx = np.nonzero(valid)
        s_idx = slot[m_idx, k_idx]
        mu, C, a = mu[m_idx, k_idx], C[m_idx, k_idx], a[m_idx, k_idx]
        z_hat, _, Hm = meas.jacobians(st["pose"][m_idx], mu, a)
        S = _sym(Hm @ C @ _t(Hm) + meas.Q)
        G = C @ _t(Hm) @ inv2(S)[0]
        A = np.eye(meas.dim) - G @ Hm
        scatter(st["lm_mean"], m_idx, s_idx, mu + np.einsum("...ij,...j->...i", G, meas.wrap(z[k_idx] - z_hat)))
        scatter(st["lm_cov"], m_idx, s_idx, _sym(A @ C @ _t(A) + G @ meas.Q @ _t(G)))
        hit[m_idx, s_idx] = True
        g_m, g_k = np.nonzero(gated)
        seen[g_m, slot[g_m, g_k]] = True
    return penalize_new_and_count_existence(
        spec, st, inp, hit, seen,
        lambda n: meas.sees(st["pose"][:, None, :], st["lm_mean"][:, :n], st["lm_anchor"][:, :n]))
