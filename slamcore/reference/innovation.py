"""Predicted observations of map slots at the predicted pose, shared by association, gating and FB3's weights."""

from __future__ import annotations

import numpy as np

from slamcore.backend import FilterSpec
from slamcore.models.motion import wrap_angle
from slamcore.reference.linalg import quad2, quad23, sym3
from slamcore.reference.slots import gather
from slamcore.state import ParticleSet


def predicted(spec: FilterSpec, st: ParticleSet, slot: np.ndarray):
    """For every particle and slot in `slot` (M, J): the predicted observation (z_r, z_b) at the predicted pose,
    its covariance L = H_s R H_s^T + H_m Sigma_j H_m^T + Q (symmetric 2x2 components), and the gathered landmark
    means (M, J, 2) and covariances (M, J, 2, 2)."""
    meas = spec.measurement
    q0, q1 = np.diag(meas.Q)
    rows = np.arange(st.M)[:, None]
    mu, C = gather(st["lm_mean"], rows, slot), gather(st["lm_cov"], rows, slot)
    pp = st["pose_pred"]
    zr, zb, Hm, Hs = meas.terms(pp[:, 0:1], pp[:, 1:2], pp[:, 2:3], mu[..., 0], mu[..., 1])
    a = quad23(Hs, tuple(c[:, None] for c in sym3(st["pose_cov"])))
    b = quad2(Hm, (C[..., 0, 0], C[..., 0, 1], C[..., 1, 1]))
    return zr, zb, (a[0] + b[0] + q0, a[1] + b[1], a[2] + b[2] + q1), mu, C


def innovation_terms(spec: FilterSpec, st: ParticleSet, z: np.ndarray, slot: np.ndarray):
    """`predicted` for the slot of each (particle, observation) (M, K), with the innovation (n0, n1) of z (K, 2)."""
    zr, zb, L, mu, C = predicted(spec, st, slot)
    return z[:, 0] - zr, wrap_angle(z[:, 1] - zb), L, mu, C
