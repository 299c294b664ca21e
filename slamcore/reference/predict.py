"""FB1 in float64 (see slamcore.blocks.predict), all of a step's readings in one pass.

Eq. 2 composed over readings r = 1..n is a prefix sum: theta_r = theta_0 + sum_{q<=r} dth_q and
x_n = x_0 + sum_r ds_r cos(theta_{r-1} + dth_r / 2) (y with sin). The covariance recurrence
R_r = G_r R_{r-1} G_r^T + V_r M_r V_r^T unrolls to R_n = sum_s J_s V_s M_s V_s^T J_s^T with J_s = G_n ... G_{s+1};
every G_r is the identity plus a shear in its third column, and such shears add, so
J_s = I + [[0, 0, A_s], [0, 0, B_s], [0, 0, 0]] with A_s, B_s the sums of the later readings' shears.
"""

from __future__ import annotations

import numpy as np

from slamcore import rng
from slamcore.backend import FilterSpec
from slamcore.blocks import StepInputs
from slamcore.models.motion import wrap_angle
from slamcore.state import ParticleSet


def fb1_normals(seed: int, step: int, index: np.ndarray, n: int) -> np.ndarray:
    """The (n, M, 2) control noise draws of particles `index` (M,): reading r uses counter draw r // 2, normals
    (0, 1) for even r and (2, 3) for odd r, so one Philox call serves two readings."""
    M = index.size
    pairs = (n + 1) // 2
    particles = np.tile(index.astype(np.uint32), pairs)
    draws = np.repeat(np.arange(pairs, dtype=np.uint32), M)
    z = rng.normals(seed, step, "FB1", particles, draws).reshape(pairs, M, 2, 2)
    return z.transpose(0, 2, 1, 3).reshape(2 * pairs, M, 2)[:n]


def _exclusive_cumsum(a: np.ndarray) -> np.ndarray:
    out = np.cumsum(a, axis=0)
    out -= a
    return out


def run(spec: FilterSpec, st: ParticleSet, inp: StepInputs) -> dict:
    u = np.asarray(inp.controls, dtype=np.float64).reshape(-1, 3)
    M, n = st.M, u.shape[0]
    pose, pred, R = st["pose"], st["pose_pred"], st["pose_cov"]
    if n == 0:
        pred[:] = pose
        R[:] = 0.0
        return {}
    motion = spec.motion
    std = motion.control_std(u)  # (n, 2)
    ds0, dth0 = motion.displacement(u)  # (n,)
    J = motion.displacement_jacobian(u)  # (n, 2, 2)
    x0, y0, t0 = pose[:, 0].copy(), pose[:, 1].copy(), pose[:, 2].copy()

    # the sample: every reading perturbed (paper eq. 4-5), then composed
    noisy = np.empty((n, M, 3))
    noisy[..., :2] = u[:, None, :2] + std[:, None, :] * fb1_normals(spec.seed, inp.step, st.index, n)
    noisy[..., 2] = u[:, None, 2]
    ds, dth = motion.displacement(noisy)  # (n, M)
    a = t0 + _exclusive_cumsum(dth) + 0.5 * dth
    pose[:, 0] = x0 + np.sum(ds * np.cos(a), axis=0)
    pose[:, 1] = y0 + np.sum(ds * np.sin(a), axis=0)
    pose[:, 2] = wrap_angle(t0 + np.sum(dth, axis=0))

    # the noise-free mean from the same start, and its covariance
    a = t0 + (_exclusive_cumsum(dth0) + 0.5 * dth0)[:, None]  # (n, M)
    c, s = np.cos(a), np.sin(a)
    step_x, step_y = ds0[:, None] * c, ds0[:, None] * s
    pred[:, 0] = x0 + step_x.sum(0)
    pred[:, 1] = y0 + step_y.sum(0)
    pred[:, 2] = wrap_angle(t0 + dth0.sum())
    # shears of G_r are (-ds sin a, ds cos a); J_s adds those of the readings after s
    A = -(np.cumsum(step_y[::-1], axis=0)[::-1] - step_y)
    B = np.cumsum(step_x[::-1], axis=0)[::-1] - step_x
    # V = W J with W = [[c, -ds/2 s], [s, ds/2 c], [0, 1]]; rows of J_s V: (v0 + A v2, v1 + B v2, v2), each scaled
    # by the reading's noise std, (row, control k, reading, particle): R = sum over k and readings of rows rows^T
    h = 0.5 * ds0[:, None]
    J0, J1, sd = (x.T[:, :, None] for x in (J[:, 0, :], J[:, 1, :], std))  # (k, n, 1)
    rows = np.empty((3, 2, n, M))
    rows[0] = (c * J0 + (A - h * s) * J1) * sd
    rows[1] = (s * J0 + (B + h * c) * J1) * sd
    rows[2] = J1 * sd
    R[:] = np.einsum("ikrm,jkrm->mij", rows, rows)  # the same sums for (i, j) and (j, i): symmetric exactly
    return {}
