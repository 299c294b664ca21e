"""A step's health, checked before any sink sees it: the estimate finite, the particle set's fields plausible, and
the estimate's move within what its odometry allows (`Health`, called by `slamcore.session.Session.update`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from slamcore.backend import KEPT_ROWS
from slamcore.blocks import written_by
from slamcore.errors import RunError
from slamcore.state import FREE

if TYPE_CHECKING:
    from slamcore.blocks import StepInputs
    from slamcore.pose_estimate import PoseEstimate
    from slamcore.scheduler import Scheduler


def check_health(k: int, inputs: StepInputs, answer: PoseEstimate, scheduler: Scheduler,
                 particles: bool = True) -> None:
    """A step whose estimate or its covariance is not finite stops the run here, before any sink sees it, with one
    line naming the step, the fields that went non-finite with the blocks that write them (where the step's
    `particles` are kept: not inside a chunk of steps), and what the step was given (finite input can still
    overflow the models: a range of 1e308)."""
    cov = answer.cov
    if np.all(np.isfinite(answer.pose)) and (cov is None or np.all(np.isfinite(cov))):
        return
    if particles:
        fields = scheduler.fetch("pose", "pose_cov", "log_weight", "lm_mean", "lm_cov", "lm_id")
        used = fields["lm_id"] != FREE
        bad = [name for name in ("pose", "pose_cov", "log_weight") if not np.all(np.isfinite(fields[name]))]
        bad += [name for name in ("lm_mean", "lm_cov") if not np.all(np.isfinite(fields[name][used]))]
        named = ", ".join(f"{name} (written by {written_by(name)})" for name in bad) \
            or "none of the particle set's fields (the estimate's own arithmetic)"
    else:
        named = "not known (the step ran inside a chunk of steps, backends.chunk, which keeps no particle set)"
    z = np.asarray(inputs.z, float)
    largest = f"; its largest observation value is {np.max(np.abs(z)):.3g}" if z.size else ""
    raise RunError(f"step {k} (t={inputs.t:.3f}): the estimate is not finite after this step's update; non-finite: "
                   f"{named}; from {len(z)} observations and {len(inputs.controls)} odometry readings{largest}; "
                   "drop the outlier from the input")


#: the pose bound's sigmas of the odometry's noise, and its margin [m] (`Health`)
JUMP_SIGMAS = 10.0
JUMP_MARGIN_M = 2.0
#: a landmark covariance is positive definite when its smallest eigenvalue is above this share of its largest
#: (a condition number below 1e12: FB2-FB4 invert it); pose covariances may be singular (a step without odometry
#: gives R = 0; two wheels' noise spans two of the pose's three dimensions) and must be positive semi-definite
LM_COV_MIN_RATIO = 1e-12
PSD_TOLERANCE = 1e-6  # of the largest eigenvalue, and the symmetry's, relative to the largest entry
SYMMETRY_TOLERANCE = 1e-4


def _not_spd(cov: np.ndarray, strict: bool) -> np.ndarray:
    """For covariances (..., D, D): which are not finite, symmetric and positive (semi-)definite."""
    cov = np.asarray(cov, float)
    cov = cov.reshape((-1, *cov.shape[-2:])) if cov.ndim == 2 else cov
    bad = ~np.isfinite(cov).all(axis=(-2, -1))
    if bad.all():  # none left (or none at all)
        return bad
    c = cov[~bad] if bad.any() else cov  # every step's case is the second: no copy
    scale = np.abs(c).max(axis=(-2, -1))
    cT = np.swapaxes(c, -1, -2)
    asym = np.abs(c - cT).max(axis=(-2, -1)) > SYMMETRY_TOLERANCE * scale
    if c.shape[-1] == 2:  # the 2-D landmarks' closed form, eigvalsh's cost at every step spared
        a, b, d = c[:, 0, 0], 0.5 * (c[:, 0, 1] + c[:, 1, 0]), c[:, 1, 1]
        half, r = 0.5 * (a + d), np.hypot(0.5 * (a - d), b)
        low_eig, top = half - r, np.abs(half) + r  # the largest |eigenvalue|: |half| + r
    else:
        eig = np.linalg.eigvalsh(0.5 * (c + cT))
        low_eig, top = eig[:, 0], np.abs(eig).max(axis=1)
    low = (low_eig <= LM_COV_MIN_RATIO * top) | (top <= 0) if strict else low_eig < -PSD_TOLERANCE * top
    bad[~bad] = asym | low
    return bad


def _not_psd3(cov: np.ndarray) -> bool:
    """`_not_spd(cov, strict=False)` of one 3 x 3 covariance in scalar arithmetic (a step's one or two pose
    covariances: numpy's per-call cost is most of the check's), its eigenvalues in closed form (Smith 1961)."""
    (a, b, c), (d, e, f), (g, h, i) = np.asarray(cov, float).tolist()
    if not all(map(math.isfinite, (a, b, c, d, e, f, g, h, i))):
        return True
    if max(abs(b - d), abs(c - g), abs(f - h)) > SYMMETRY_TOLERANCE * max(map(abs, (a, b, c, d, e, f, g, h, i))):
        return True
    b, c, f = 0.5 * (b + d), 0.5 * (c + g), 0.5 * (f + h)
    off = b * b + c * c + f * f
    if off == 0.0:
        eig = (a, e, i)
    else:
        q = (a + e + i) / 3.0
        p = math.sqrt(((a - q) ** 2 + (e - q) ** 2 + (i - q) ** 2 + 2.0 * off) / 6.0)
        A, E, I, B, C, F = (a - q) / p, (e - q) / p, (i - q) / p, b / p, c / p, f / p  # noqa: E741
        r = 0.5 * (A * (E * I - F * F) - B * (B * I - F * C) + C * (B * F - E * C))  # det((cov - q I) / p) / 2
        phi = math.acos(min(1.0, max(-1.0, r))) / 3.0
        top, low = q + 2.0 * p * math.cos(phi), q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)
        eig = (top, low, 3.0 * q - top - low)
    top = max(map(abs, eig))
    return min(eig) < -PSD_TOLERANCE * top


class Health:
    """The run's health after each step (`check`, before any sink sees the step): `check_health` (the estimate
    finite), then plausibility, each failure one line naming the step and the cause (exit 1):

    - NaN log-weights (FB3 weighs, FB5 normalises);
    - the highest-weight particle's pose covariance (`pose_cov`) and the estimate's covariance that are not finite,
      symmetric and positive semi-definite, and that particle's used landmark covariances (`lm_cov`) that are not
      positive definite (smallest eigenvalue above `LM_COV_MIN_RATIO` of the largest) or whose means are not
      finite;
    - the estimate moving further in one step than its particles could: no particle of the step before lay
      further than `spread` from that step's estimate, each moved along the step's odometry (path length
      `travel`, the sum of |delta_s| of its readings) with its noise (std `sigma` of that length, from the motion
      model's noise); the new estimate lies within the new particles, so it moved at most
      spread + travel + JUMP_SIGMAS * sigma + JUMP_MARGIN_M (the margin for the measurement's pull in FB3).

    Where a device backend reduces the particle summary (`Scheduler.summary`), the NaN check is its count of
    non-finite weights and poses (the host copies are read only when it finds one, for the line), the best
    particle is its argmax, and `spread` its box's farthest corner from the estimate: a bound, never below the
    particles' own largest distance, so the check allows no less than with the particles read back.
    """

    def __init__(self, scheduler: Scheduler):
        self.scheduler = scheduler
        self.motion = scheduler.spec.motion
        self.last = np.asarray(scheduler.state["pose"], float).mean(axis=0)  # every particle starts there
        self.spread = 0.0

    def travel(self, controls: np.ndarray, ds: np.ndarray | None = None) -> tuple[float, float]:
        """The path length of a step's readings and its std under the motion model's noise (`ds`: the readings'
        delta_s where the caller has them)."""
        u = np.asarray(controls, float).reshape(-1, 3)
        if not len(u):
            return 0.0, 0.0
        ds = self.motion.displacement(u)[0] if ds is None else ds
        J = self.motion.displacement_jacobian(u)[..., 0, :]  # d(delta_s)/d(u1, u2)
        var = np.sum((J * self.motion.control_std(u)) ** 2)
        return float(np.sum(np.abs(ds))), float(np.sqrt(var))

    def check(self, k: int, inputs: StepInputs, answer: PoseEstimate, particles: bool = True,
              ds: np.ndarray | None = None) -> None:
        """Stop the run (RunError, one line) when step k's estimate is not finite or not plausible. A step whose
        `particles` are not kept (inside a chunk of steps, `backends.chunk`) is checked the same way from what the
        chunk kept of it (its summary, pose, log_weight and best particle's KEPT_ROWS), but for the fields named in
        `check_health`'s line. `ds`: the step's readings' delta_s, where the caller has them."""
        scheduler = self.scheduler
        check_health(k, inputs, answer, scheduler, particles)
        where = f"step {k} (t={inputs.t:.3f})"
        summary = scheduler.summary()  # a device backend's: the poses and weights stay where they are
        f = scheduler.fetch("pose", "log_weight") if summary is None or summary.bad else None
        if f is not None and np.any(np.isnan(f["log_weight"])):
            raise RunError(f"{where}: NaN log-weights (written by {written_by('log_weight')}) after this step's "
                           f"update, from {inputs.K} observations; check the measurement model's noise "
                           "(measurement.sigma_*) and the input")
        m = scheduler.best_particle()
        p = scheduler.fetch_particle(m, *KEPT_ROWS)
        if answer.cov is not None and _not_psd3(answer.cov):
            raise RunError(f"{where}: the estimate's covariance is not symmetric positive semi-definite; check the "
                           "motion and measurement noise")
        if _not_psd3(p["pose_cov"]):
            u = np.abs(np.asarray(inputs.controls, float)[..., :2])
            largest = f", whose largest value is {u.max():.3g}" if u.size else ""
            raise RunError(f"{where}: particle {m}'s pose covariance (pose_cov, written by {written_by('pose_cov')}) "
                           f"is not symmetric positive semi-definite, from {len(u)} odometry readings{largest}; drop "
                           "an outlier from the input, else check motion.noise_abs and motion.noise_rel")
        used = p["lm_id"] != FREE
        bad = _not_spd(p["lm_cov"][used], strict=True) | ~np.all(np.isfinite(p["lm_mean"][used]), axis=-1)
        if bad.any():
            ids = p["lm_id"][used][bad]
            raise RunError(f"{where}: {int(bad.sum())} landmark covariances of the highest-weight particle {m} "
                           f"(lm_cov, written by {written_by('lm_cov')}; landmark ids {', '.join(map(str, ids[:5]))}"
                           f"{', ...' if len(ids) > 5 else ''}) are not positive definite or not finite; the "
                           "measurement noise (measurement.sigma_*) may be too small for the data, or an "
                           f"observation absurd (the step's largest value is "
                           f"{np.max(np.abs(inputs.z)) if inputs.K else 0:.3g})")
        self._moved(where, inputs, answer, summary, f, ds)

    def _moved(self, where: str, inputs: StepInputs, answer: PoseEstimate, summary, f=None, ds=None) -> None:
        """The move's bound (`Health`), then the estimate and the particles' spread kept for the next step's (from
        the summary's box, or the poses `f` read back)."""
        travel, sigma = self.travel(inputs.controls, ds)
        allowed = self.spread + travel + JUMP_SIGMAS * sigma + JUMP_MARGIN_M
        moved = float(np.hypot(*(np.asarray(answer.pose[:2], float) - self.last[:2])))
        if moved > allowed:
            raise RunError(f"{where}: the estimate moved {moved:.3g} m in one step, but the odometry allows "
                           f"{allowed:.3g} m ({travel:.3g} m travelled, its noise {sigma:.3g} m std x "
                           f"{JUMP_SIGMAS:g}, the particles' spread {self.spread:.3g} m, {JUMP_MARGIN_M:g} m margin); "
                           "the filter diverged: check the measurement noise (measurement.sigma_*) against the data")
        self.last = np.asarray(answer.pose, float)
        self.spread = summary.spread(self.last) if f is None else \
            float(np.max(np.hypot(*(f["pose"][:, :2] - self.last[:2]).T), initial=0.0))
