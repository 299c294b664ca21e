"""FB1 in float64 (see slamcore.blocks.predict)."""

from __future__ import annotations

import numpy as np

from slamcore import rng
from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.models.motion import wrap_angle
from slamcore.state import ParticleSet


def fb1_normals(seed: int, step: int, M: int, n: int) -> np.ndarray:
    """The (n, M, 2) wheel/control noise draws: reading r uses counter draw r // 2, normals (0, 1) for even r
    and (2, 3) for odd r, so one Philox call serves two readings."""
    pairs = (n + 1) // 2
    particles = np.tile(np.arange(M, dtype=np.uint32), pairs)
    draws = np.repeat(np.arange(pairs, dtype=np.uint32), M)
    z = rng.normals(seed, step, "FB1", particles, draws).reshape(pairs, M, 2, 2)
    return z.transpose(0, 2, 1, 3).reshape(2 * pairs, M, 2)[:n]


def run(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    u = np.asarray(inp.controls, dtype=np.float64).reshape(-1, 3)
    M, n = st.M, u.shape[0]
    pose = st["pose"]
    x, y, t = pose[:, 0].copy(), pose[:, 1].copy(), pose[:, 2].copy()
    mx, my, mt = x.copy(), y.copy(), t.copy()
    zero = np.zeros(M)
    Rxx, Rxy, Rxt, Ryy, Ryt, Rtt = (zero,) * 6
    if n:
        motion = spec.motion
        noise = fb1_normals(spec.seed, inp.step, M, n)
        std = motion.control_std(u)  # (n, 2)
        ds0, dth0 = motion.displacement(u)  # (n,)
        J = motion.displacement_jacobian(u)  # (n, 2, 2)
        for r in range(n):
            noisy = np.empty((M, 3))
            noisy[:, :2] = u[r, :2] + std[r] * noise[r]
            noisy[:, 2] = u[r, 2]
            ds, dth = motion.displacement(noisy)
            a = t + 0.5 * dth
            x, y, t = x + ds * np.cos(a), y + ds * np.sin(a), wrap_angle(t + dth)
            # the noise-free mean and its covariance: R <- G R G^T + V diag(std^2) V^T, V = W J
            a = mt + 0.5 * dth0[r]
            c, s = np.cos(a), np.sin(a)
            g02, g12 = -ds0[r] * s, ds0[r] * c
            Rxx, Rxy, Rxt, Ryy, Ryt = (Rxx + 2 * g02 * Rxt + g02 * g02 * Rtt,
                                       Rxy + g02 * Ryt + g12 * Rxt + g02 * g12 * Rtt,
                                       Rxt + g02 * Rtt, Ryy + 2 * g12 * Ryt + g12 * g12 * Rtt, Ryt + g12 * Rtt)
            w01, w11 = -0.5 * ds0[r] * s, 0.5 * ds0[r] * c  # W = [[c, w01], [s, w11], [0, 1]]
            (j00, j01), (j10, j11) = J[r]
            v = ((c * j00 + w01 * j10, c * j01 + w01 * j11), (s * j00 + w11 * j10, s * j01 + w11 * j11),
                 (j10 + zero, j11 + zero))
            v0, v1 = std[r] ** 2
            Rxx = Rxx + v[0][0] ** 2 * v0 + v[0][1] ** 2 * v1
            Rxy = Rxy + v[0][0] * v[1][0] * v0 + v[0][1] * v[1][1] * v1
            Rxt = Rxt + v[0][0] * v[2][0] * v0 + v[0][1] * v[2][1] * v1
            Ryy = Ryy + v[1][0] ** 2 * v0 + v[1][1] ** 2 * v1
            Ryt = Ryt + v[1][0] * v[2][0] * v0 + v[1][1] * v[2][1] * v1
            Rtt = Rtt + v[2][0] ** 2 * v0 + v[2][1] ** 2 * v1
            mx, my, mt = mx + ds0[r] * c, my + ds0[r] * s, wrap_angle(mt + dth0[r])
    pose[:, 0], pose[:, 1], pose[:, 2] = x, y, t
    pred = st["pose_pred"]
    pred[:, 0], pred[:, 1], pred[:, 2] = mx, my, mt
    R = st["pose_cov"]
    R[:, 0, 0], R[:, 1, 1], R[:, 2, 2] = Rxx, Ryy, Rtt
    R[:, 0, 1] = R[:, 1, 0] = Rxy
    R[:, 0, 2] = R[:, 2, 0] = Rxt
    R[:, 1, 2] = R[:, 2, 1] = Ryt
    return {}
