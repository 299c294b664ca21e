"""Fit the unicycle odometry noise and the range-bearing noise of UTIAS MRCLAM to its ground truth.

    python benchmarks/fit_utias_noise.py $SLAMCORE_DATA/utias-mrclam/MRCLAM_Dataset6

Odometry: over windows of `--window` seconds, the displacement and rotation that the odometry integrates against
those of the Vicon ground truth: first the least-squares scale of each (`motion.scale`), then the error's standard
deviation divided by sqrt(window), the 1 s noise of the rates (the model's convention), also as a fraction of |v|
and |w|. Measurements: range and bearing against the
values predicted from the ground-truth pose and the surveyed landmarks. One fit for all five robots.
"""

from __future__ import annotations

import argparse
from types import SimpleNamespace

import numpy as np

from slamcore.models import RangeBearing, Unicycle
from slamcore.models.motion import compose, wrap_angle
from slamcore.sources.utias import UtiasOptions, UtiasSource


def odometry_lag(path: str, window: float = 0.5) -> tuple[float, float, float]:
    """The time shift of the odometry that best explains Vicon's heading changes over `window` s, over all robots:
    (lag [s], RMS heading error per window at that lag, at no lag [rad])."""
    lags = np.arange(0.0, 0.401, 0.025)
    sq = np.zeros(len(lags))
    for robot in range(1, 6):
        src = UtiasSource(UtiasOptions(path=path, robot=robot), SimpleNamespace(seed=0))
        gt, odo = src.gt, src.odo
        turned = np.concatenate([[0.0], np.cumsum(odo[:-1, 2] * np.diff(odo[:, 0]))])
        T = np.arange(max(gt[0, 0], odo[0, 0]) + 5, min(gt[-1, 0], odo[-1, 0]) - 5, window)
        true = np.diff(np.interp(T, gt[:, 0], np.unwrap(gt[:, 3])))
        for i, lag in enumerate(lags):
            o = np.diff(np.interp(T - lag, odo[:, 0], turned))
            sq[i] += np.mean((o * (o @ true) / (o @ o) - true) ** 2)
    rms = np.sqrt(sq / 5)
    return float(lags[rms.argmin()]), float(rms.min()), float(rms[0])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("path")
    ap.add_argument("--window", type=float, default=1.0)
    ap.add_argument("--lag", type=float, default=0.0, help="source.odometry_lag_s to fit the noise with")
    args = ap.parse_args()
    e_ds, e_dth, v_abs, w_abs, e_r, e_b, rng_all, brg_all = [], [], [], [], [], [], [], []
    odo_s, true_s, odo_t, true_t, win_dt = [], [], [], [], []
    for robot in range(1, 6):
        src = UtiasSource(UtiasOptions(path=args.path, robot=robot, max_step_s=args.window,
                                             odometry_lag_s=args.lag),
                          SimpleNamespace(seed=0))
        model = Unicycle()
        prev_truth = src.initial_pose()
        for step in src.steps():
            pose = prev_truth.copy()
            ds, dth = model.displacement(step.controls)
            for a, b in zip(ds, dth, strict=True):
                pose = compose(pose, a, b)
            dt = step.controls[:, 2].sum()
            c, s = np.cos(prev_truth[2]), np.sin(prev_truth[2])
            d = step.truth[:2] - prev_truth[:2]
            true_fwd = c * d[0] + s * d[1]
            dd = pose[:2] - prev_truth[:2]
            odo_fwd = c * dd[0] + s * dd[1]
            if dt > 0.5 * args.window:
                win_dt.append(dt)
                odo_s.append(odo_fwd)
                true_s.append(true_fwd)
                odo_t.append(dth.sum())
                true_t.append(wrap_angle(step.truth[2] - prev_truth[2]))
                e_ds.append((odo_fwd - true_fwd) / np.sqrt(dt))
                e_dth.append(wrap_angle(pose[2] - step.truth[2]) / np.sqrt(dt))
                v_abs.append(abs(ds.sum()) / dt)
                w_abs.append(abs(dth.sum()) / dt)
            if len(step.z):
                zhat = RangeBearing().predict(step.truth[None], src.landmarks()[np.searchsorted(
                    src.landmark_ids(), step.ids)])
                e_r.extend(step.z[:, 0] - zhat[:, 0])
                e_b.extend(wrap_angle(step.z[:, 1] - zhat[:, 1]))
                rng_all.extend(step.z[:, 0])
                brg_all.extend(step.z[:, 1])
            prev_truth = step.truth
    lag, rms_lag, rms0 = odometry_lag(args.path)
    print(f"odometry lag: Vicon turns {lag:.3f} s after the odometry says (heading error per 0.5 s: RMS "
          f"{rms_lag:.4f} rad at that lag, {rms0:.4f} at none; source.odometry_lag_s)")
    e_ds, e_dth, v_abs, w_abs = map(np.array, (e_ds, e_dth, v_abs, w_abs))
    odo_s, true_s, odo_t, true_t = map(np.array, (odo_s, true_s, odo_t, true_t))
    sv = float(odo_s @ true_s / (odo_s @ odo_s))
    sw = float(odo_t @ true_t / (odo_t @ odo_t))
    print(f"odometry scale (true = scale * odometry): v {sv:.3f}, w {sw:.3f}  (motion.scale)")
    root_dt = np.array(win_dt) ** 0.5
    e_ds = (sv * odo_s - true_s) / root_dt  # the errors left after calibration, per sqrt(s)
    e_dth = wrap_angle(sw * odo_t - true_t) / root_dt
    e_r, e_b = np.array(e_r), np.array(e_b)
    print(f"odometry, {len(e_ds)} windows of {args.window} s, all robots")
    print(f"  forward error per sqrt(s): std {e_ds.std():.4f} m, mean {e_ds.mean():+.4f}; robust std "
          f"{1.4826 * np.median(np.abs(e_ds - np.median(e_ds))):.4f}")
    print(f"  heading error per sqrt(s): std {e_dth.std():.4f} rad, mean {e_dth.mean():+.4f}; robust std "
          f"{1.4826 * np.median(np.abs(e_dth - np.median(e_dth))):.4f}")
    for name, e, mag in (("v", e_ds, v_abs), ("w", e_dth, w_abs)):
        A = np.column_stack([np.ones_like(mag), mag])
        coef, *_ = np.linalg.lstsq(A, np.abs(e) * np.sqrt(np.pi / 2), rcond=None)
        print(f"  |error| ~ a + b |{name}|: a = {coef[0]:.4f}, b = {coef[1]:.4f}")
    print(f"measurements: {len(e_r)}")
    for name, e in (("range [m]", e_r), ("bearing [rad]", e_b)):
        mad = 1.4826 * np.median(np.abs(e - np.median(e)))
        q = np.percentile(np.abs(e), [50, 90, 99])
        print(f"  {name}: std {e.std():.4f}, robust std {mad:.4f}, median {np.median(e):+.4f}, "
              f"|e| 50/90/99% {q[0]:.3f}/{q[1]:.3f}/{q[2]:.3f}")
    print(f"  range seen: {np.min(rng_all):.2f}..{np.max(rng_all):.2f} m; bearing {np.min(brg_all):.2f}.."
          f"{np.max(brg_all):.2f} rad")


if __name__ == "__main__":
    main()
