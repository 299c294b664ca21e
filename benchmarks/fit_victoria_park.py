"""Fit the ACFR car's models of Victoria Park to its GPS, as benchmarks/fit_utias_noise.py does for UTIAS.

    python benchmarks/fit_victoria_park.py $SLAMCORE_DATA/victoria-park [--map MAP --trajectory TUM]

Stage 1, the odometry (GPS only, no filter run, so nothing here depends on a seed):
- segments: the log cut into windows of `--window` s every half window, kept where the GPS (after the source's
  multipath filter) has no gap over `--max-gap` s and the car rolled at least `--min-path` m: chosen from the log
  alone, deterministically;
- calibration: the speed scale (`motion.scale[0]`), the steering scale (`motion.scale[1]`) and offset
  (`motion.steering_offset`) and the odometry's time offset (`source.odometry_lag_s`) that make the dead-reckoned
  track of the laser (the point the GPS measures, `source.gps_point`) fit the GPS fixes of every segment after a
  rigid SE(2) alignment of each (its start pose is unknown), by Gauss-Newton with Huber weights;
- noise, with that calibration, from the growth of the residuals with the window length T (2, 4, 8 s): the
  squared error of the chord length between two fixes T apart, regressed on [1, T, sum v^2 dt], gives the speed's
  std per 1 s reading (noise_abs[0], noise_rel[0]; the GPS's own error is the intercept); the squared error of the
  turn between two consecutive chords, regressed on the steering noise's predicted variance and the GPS's
  (1 / chord^2), gives the steering's std per 1 s reading (noise_abs[1]).

Stage 2, the trees (`--map` and `--trajectory`, or `--run`): the range and bearing noise from the
re-observations of a map: every detection is matched to the nearest landmark of MAP (rows `x y` or `id x y`)
within `--gate` m of where the trajectory (TUM rows; the rear-axle pose, as slamcore writes it) puts it, and the
residuals' robust std is the fit. Meant for the smoothed map and trajectory of `slamcore smooth`; any run's map
and trajectory in one frame will do. `--run RUN_DIR` takes a run folder's map_smoothed.csv and
trajectory_smoothed.tum (`slamcore smooth RUN_DIR`) or, before it is smoothed, its best particle (its last map in
run.mcap, its path best_path.tum), whose residuals come out smaller than the sensor's noise (the map was fitted to
them).

The table goes to stdout and the figures to benchmarks/results/victoria_park_fit.json (`--json`).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from slamcore.errors import SlamcoreError
from slamcore.models import Ackermann
from slamcore.models.motion import wrap_angle
from slamcore.sources.victoria_park import LASER_MOUNT, VictoriaParkOptions, VictoriaParkSource

#: today's configs/victoria_park.yaml
TODAY = {"speed_scale": 1.0, "steering_scale": 1.0, "steering_offset": 0.0, "odometry_lag_s": 0.0}
NAMES = tuple(TODAY)
#: a small change of each parameter (for the numeric Jacobian)
STEPS = (1e-4, 1e-4, 1e-5, 1e-3)


def car(p: np.ndarray) -> Ackermann:
    """The ACFR car's motion model (configs/victoria_park.yaml's geometry) with parameters p (NAMES' order)."""
    return Ackermann(wheelbase=2.83, encoder_offset=0.76, scale=(float(p[0]), float(p[1])),
                     steering_offset=float(p[2]))


def dead_reckon(odo: np.ndarray, p: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The rear-axle poses (len(t), 3; heading unwrapped) at times t of the odometry (t, speed, steering) held
    between readings and moved by `p`'s lag, integrated from the origin by eq. 2 with `p`'s model."""
    tau = odo[:, 0] + p[3]
    ds, dth = car(p).displacement(np.column_stack([odo[:-1, 1:3], np.diff(tau)]))
    heading = np.concatenate([[0.0], np.cumsum(dth)])
    mid = heading[:-1] + 0.5 * dth
    x = np.concatenate([[0.0], np.cumsum(ds * np.cos(mid))])
    y = np.concatenate([[0.0], np.cumsum(ds * np.sin(mid))])
    return np.column_stack([np.interp(t, tau, x), np.interp(t, tau, y), np.interp(t, tau, heading)])


def at_point(poses: np.ndarray, point: tuple[float, float]) -> np.ndarray:
    """The vehicle-fixed `point` (x ahead, y left) of each pose, (N, 2)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    return poses[:, :2] + np.column_stack([c * point[0] - s * point[1], s * point[0] + c * point[1]])


def rigid_residuals(q: np.ndarray, g: np.ndarray) -> np.ndarray:
    """g minus q after the rotation and translation that fit q to g best (least squares), (N, 2)."""
    qc, gc = q - q.mean(0), g - g.mean(0)
    h = qc.T @ gc
    a = np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    r = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    return gc - qc @ r.T


def segments(gps: np.ndarray, odo: np.ndarray, window: float, max_gap: float, min_path: float) -> list[np.ndarray]:
    """Index arrays into `gps` of the windows of `window` s, every half window, whose fixes leave no gap over
    `max_gap` s (also at the window's ends) and along which the wheels rolled `min_path` m or more."""
    t = gps[:, 0]
    rolled = dead_reckon_path(odo, t)
    out = []
    for start in np.arange(t[0], t[-1] - window, 0.5 * window):
        i = np.nonzero((t >= start) & (t <= start + window))[0]
        if len(i) < 3:
            continue
        gaps = np.diff(np.concatenate([[start], t[i], [start + window]]))
        if gaps.max() <= max_gap and rolled[i[-1]] - rolled[i[0]] >= min_path:
            out.append(i)
    return out


def dead_reckon_path(odo: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Distance rolled by each of times t (the wheel speed integrated as it reads)."""
    cum = np.concatenate([[0.0], np.cumsum(np.abs(odo[:-1, 1]) * np.diff(odo[:, 0]))])
    return np.interp(t, odo[:, 0], cum)


def residuals(p: np.ndarray, odo: np.ndarray, gps: np.ndarray, segs: list[np.ndarray]) -> np.ndarray:
    """Every segment's GPS fixes minus its dead-reckoned laser track after aligning the two, flattened."""
    q = at_point(dead_reckon(odo, p, gps[:, 0]), LASER_MOUNT[:2])
    return np.concatenate([rigid_residuals(q[i], gps[i, 1:3]).ravel() for i in segs])


def calibrate(odo: np.ndarray, gps: np.ndarray, segs: list[np.ndarray], iterations: int = 12) -> tuple[np.ndarray,
                                                                                                         np.ndarray]:
    """Gauss-Newton with Huber weights (k = 1.5 robust std) from today's parameters: (p, its 1-sigma errors)."""
    p = np.array(list(TODAY.values()))
    for _ in range(iterations):
        r = residuals(p, odo, gps, segs)
        J = np.column_stack([(residuals(p + np.eye(4)[k] * h, odo, gps, segs) - r) / h
                             for k, h in enumerate(STEPS)])
        k = 1.5 * 1.4826 * np.median(np.abs(r))
        w = np.minimum(1.0, k / np.maximum(np.abs(r), 1e-12))
        A = J.T @ (w[:, None] * J)
        step = np.linalg.solve(A, -J.T @ (w * r))
        p = p + step
        if np.all(np.abs(step) < 0.01 * np.array(STEPS)):
            break
    r = residuals(p, odo, gps, segs)
    dof = max(len(r) - 4, 1)
    sigma2 = float(w @ r**2) / dof
    # segments of 5 Hz fixes are correlated along their length: the errors are scaled by sqrt(fixes a segment)
    per_seg = np.mean([len(i) for i in segs])
    return p, np.sqrt(np.diag(np.linalg.inv(A)) * sigma2 * per_seg)


def pairs(gps: np.ndarray, T: float, max_gap: float) -> np.ndarray:
    """(i, j, k) triples of fixes about T s apart each (t_j - t_i and t_k - t_j within 10%), no gap over
    `max_gap` s between them, starting at every fix."""
    t = gps[:, 0]
    gap_before = np.concatenate([[0.0], np.cumsum(np.diff(t) > max_gap)])
    j = np.searchsorted(t, t + T)
    k = np.searchsorted(t, t + 2 * T)
    ok = k < len(t)
    i, j, k = np.nonzero(ok)[0], j[ok], k[ok]
    ok = (np.abs(t[j] - t[i] - T) < 0.1 * T) & (np.abs(t[k] - t[j] - T) < 0.1 * T) & (gap_before[k] == gap_before[i])
    return np.column_stack([i[ok], j[ok], k[ok]])


def reading_sums(odo: np.ndarray, p: np.ndarray, t_a: np.ndarray, t_b: np.ndarray, weight) -> np.ndarray:
    """For each interval [t_a, t_b]: the sum over the odometry's readings of weight(readings, fraction of the
    interval at the reading) * dt, by sampling each interval at 0.05 s."""
    model = car(p)
    n = np.maximum(2, np.ceil((t_b - t_a) / 0.05).astype(int))
    out = np.empty(len(t_a))
    tau = odo[:, 0] + p[3]
    for m, (a, b, nm) in enumerate(zip(t_a, t_b, n, strict=True)):
        f = (np.arange(nm) + 0.5) / nm
        r = odo[np.clip(np.searchsorted(tau, a + f * (b - a)) - 1, 0, len(odo) - 1), 1:3]
        u = np.column_stack([r, np.full(nm, (b - a) / nm)])
        out[m] = np.sum(weight(model, u, f) * u[:, 2])
    return out


def fit_noise(odo: np.ndarray, gps: np.ndarray, p: np.ndarray, max_gap: float) -> dict:
    """The speed and steering noise per 1 s reading and the GPS's error, from chords of 2, 4 and 8 s."""
    pose = dead_reckon(odo, p, gps[:, 0])
    q, g = at_point(pose, LASER_MOUNT[:2]), gps[:, 1:3]
    rows_s, rows_h, e_s, e_h = [], [], [], []
    for T in (2.0, 4.0, 8.0):
        ijk = pairs(gps, T, max_gap)[:: max(1, int(T))]  # one triple a T/5 s: fewer overlapping ones
        i, j, k = ijk.T
        cg, cq = np.hypot(*(g[j] - g[i]).T), np.hypot(*(q[j] - q[i]).T)
        moving = cg > 2.0 * T * 0.5  # at least 1 m/s: a chord's direction means something
        i, j, k, cg, cq = i[moving], j[moving], k[moving], cg[moving], cq[moving]
        t = gps[:, 0]
        v2 = reading_sums(odo, p, t[i], t[j], lambda m, u, f: m.displacement(u)[0] ** 2 / u[:, 2] ** 2)
        rows_s.append(np.column_stack([np.ones(len(i)), t[j] - t[i], v2]))
        e_s.append(cg - cq)
        turn = [np.arctan2(*(x[k] - x[j]).T[::-1]) - np.arctan2(*(x[j] - x[i]).T[::-1]) for x in (g, q)]
        c2 = np.hypot(*(g[k] - g[j]).T)

        def steer_var(m, u, f, half):
            # d(heading rate)/d(steering) squared, times the reading's influence on the turn between the chords
            h = 1e-6
            rate = (m.displacement(u + [0, h, 0])[1] - m.displacement(u)[1]) / h / u[:, 2]
            return (rate * (f if half == 0 else 1 - f)) ** 2

        x1 = reading_sums(odo, p, t[i], t[j], lambda m, u, f: steer_var(m, u, f, 0))
        x2 = reading_sums(odo, p, t[j], t[k], lambda m, u, f: steer_var(m, u, f, 1))
        rows_h.append(np.column_stack([x1 + x2, 1.0 / cg**2 + 1.0 / c2**2]))
        e_h.append(wrap_angle(turn[0] - turn[1]))
    A_s, b_s = np.concatenate(rows_s), np.concatenate(e_s) ** 2
    A_h, b_h = np.concatenate(rows_h), np.concatenate(e_h) ** 2
    cs = robust_lstsq(A_s, b_s)
    ch = robust_lstsq(A_h, b_h)
    return {"speed_noise_abs": float(np.sqrt(max(cs[1], 0.0))), "speed_noise_rel": float(np.sqrt(max(cs[2], 0.0))),
            "gps_chord_error_m": float(np.sqrt(max(cs[0], 0.0) / 2)),
            "steering_noise_abs": float(np.sqrt(max(ch[0], 0.0))),
            "gps_turn_error_m": float(np.sqrt(max(ch[1], 0.0))),
            "chords": int(len(b_s)), "turns": int(len(b_h))}


def robust_lstsq(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Least squares of squared errors b on A, the worst 2% dropped (multipath the GPS filter let through)."""
    keep = b <= np.percentile(b, 98)
    return np.linalg.lstsq(A[keep], b[keep], rcond=None)[0]


def read_map(path: Path) -> np.ndarray:
    """A map file's landmarks (L, 2): rows `x y` or `id x y` (the last two columns), separated by spaces or commas;
    `#` comments and a header line (slamcore smooth's map_smoothed.csv: `id,x,y`) skipped."""
    rows = []
    for line in path.read_text().splitlines():
        fields = line.split("#")[0].replace(",", " ").split()
        try:
            rows.append([float(v) for v in fields[-2:]])
        except ValueError:
            continue  # the header
    return np.array([r for r in rows if len(r) == 2]).reshape(-1, 2)


def run_map(run: Path) -> np.ndarray:
    """The best particle's last map in a run's run.mcap (its last /slam/landmarks), (L, 2)."""
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    from slamcore.record import channels as ch
    from slamcore.record.reader import log_messages, open_log

    path = run / "run.mcap"
    f, reader, _ = open_log(path)
    try:
        last = None
        for _, m in log_messages(reader, path, [ch.LANDMARKS]):
            last = m.data
    finally:
        f.close()
    if last is None:
        raise SystemExit(f"{path}: no map logged (/slam/landmarks); run with output.sinks.mcap")
    scene = SceneUpdate()
    scene.ParseFromString(last)
    return np.array([[s.pose.position.x, s.pose.position.y] for e in scene.entities for s in e.spheres])


def read_tum(path: Path) -> np.ndarray:
    """TUM rows `t x y z qx qy qz qw` as (N, 4): t, x, y, yaw (unwrapped)."""
    a = np.atleast_2d(np.loadtxt(path, comments="#"))
    yaw = 2.0 * np.arctan2(a[:, 6], a[:, 7])
    return np.column_stack([a[:, 0], a[:, 1], a[:, 2], np.unwrap(yaw)])


def fit_trees(src: VictoriaParkSource, lm: np.ndarray, traj: np.ndarray, gate: float) -> dict:
    """Range and bearing residuals of every detection against the nearest landmark of `lm` within `gate` m."""
    z = src.meas[(src.meas[:, 0] >= traj[0, 0]) & (src.meas[:, 0] <= traj[-1, 0])]
    pose = np.column_stack([np.interp(z[:, 0], traj[:, 0], traj[:, c]) for c in (1, 2, 3)])
    sensor = np.column_stack([at_point(pose, LASER_MOUNT[:2]), pose[:, 2]])
    world = sensor[:, :2] + z[:, 1:2] * np.column_stack([np.cos(sensor[:, 2] + z[:, 2]),
                                                         np.sin(sensor[:, 2] + z[:, 2])])
    d = np.hypot(world[:, None, 0] - lm[None, :, 0], world[:, None, 1] - lm[None, :, 1])
    near = d.argmin(1)
    ok = d[np.arange(len(z)), near] <= gate
    rel = lm[near[ok]] - sensor[ok, :2]
    e_r = z[ok, 1] - np.hypot(*rel.T)
    e_b = wrap_angle(z[ok, 2] - (np.arctan2(rel[:, 1], rel[:, 0]) - sensor[ok, 2]))
    out = {"detections": int(len(z)), "matched": int(ok.sum())}
    for name, e in (("range_m", e_r), ("bearing_rad", e_b)):
        out[name] = {"std": float(e.std()), "robust_std": float(1.4826 * np.median(np.abs(e - np.median(e)))),
                     "median": float(np.median(e))}
    return out


def table(before: np.ndarray, after: np.ndarray, err: np.ndarray, rms: tuple[float, float]) -> str:
    """The calibration's table (markdown)."""
    lines = ["| parameter | config key | today | fitted | 1-sigma |", "|---|---|---|---|---|"]
    keys = ("motion.scale[0]", "motion.scale[1]", "motion.steering_offset [rad]", "source.odometry_lag_s [s]")
    for name, key, b, a, e in zip(NAMES, keys, before, after, err, strict=True):
        lines.append(f"| {name} | {key} | {b:g} | {a:.4f} | {e:.4f} |")
    lines.append(f"| segment residual RMS [m] | | {rms[0]:.3f} | {rms[1]:.3f} | |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("path", help="the victoria-park folder")
    ap.add_argument("--window", type=float, default=30.0, help="segment length [s]")
    ap.add_argument("--max-gap", type=float, default=5.0,
                    help="longest GPS gap inside a segment (trees hide the sky) [s]")
    ap.add_argument("--min-path", type=float, default=20.0, help="shortest path a segment rolls [m]")
    ap.add_argument("--map", type=Path, help="stage 2: a map (x y rows), e.g. slamcore smooth's")
    ap.add_argument("--trajectory", type=Path, help="stage 2: the trajectory (TUM) of the map's frame")
    ap.add_argument("--run", type=Path, help="stage 2 from a run folder: slamcore smooth's map_smoothed.csv and "
                    "trajectory_smoothed.tum there, else its best particle (its last map in run.mcap, its path "
                    "best_path.tum: run with --set output.best_path=true)")
    ap.add_argument("--gate", type=float, default=2.0, help="stage 2: farthest match of a detection [m]")
    ap.add_argument("--json", type=Path, default=Path("benchmarks/results/victoria_park_fit.json"))
    args = ap.parse_args()
    if args.run is not None and not args.run.is_dir():
        raise SystemExit(f"fit_victoria_park: --run {args.run}: no such run folder")
    try:
        src = VictoriaParkSource(VictoriaParkOptions(path=args.path, scans=False),
                                 SimpleNamespace(seed=0, motion=car(np.array(list(TODAY.values())))))
    except SlamcoreError as exc:  # not a Victoria Park folder: the source's own line, no traceback
        raise SystemExit(f"fit_victoria_park: {exc}") from None
    odo, gps = src.inputs, src.gps
    segs = segments(gps, odo, args.window, args.max_gap, args.min_path)
    p0 = np.array(list(TODAY.values()))
    p, err = calibrate(odo, gps, segs)
    rms = tuple(float(np.sqrt(np.mean(residuals(x, odo, gps, segs) ** 2))) for x in (p0, p))
    print(f"{len(segs)} segments of {args.window:g} s ({sum(len(i) for i in segs)} GPS fixes), no filter run")
    print(table(p0, p, err, rms))
    noise = {"today": fit_noise(odo, gps, p0, args.max_gap), "fitted": fit_noise(odo, gps, p, args.max_gap)}
    print("noise per 1 s reading (motion.noise_abs / noise_rel; configs/victoria_park.yaml: abs [0.5, 0.04], "
          "rel [0.05, 0])")
    for which, n in noise.items():
        print(f"  {which} calibration: speed abs {n['speed_noise_abs']:.4f} m/s + rel {n['speed_noise_rel']:.4f} "
              f"(root-sum-square), steering {n['steering_noise_abs']:.4f} rad; GPS chord error "
              f"{n['gps_chord_error_m']:.3f} m, turn term {n['gps_turn_error_m']:.3f} m "
              f"({n['chords']} chords, {n['turns']} turns)")
    out = {"segments": len(segs), "window_s": args.window, "fixes": int(sum(len(i) for i in segs)),
           "today": dict(zip(NAMES, p0.tolist(), strict=True)), "fitted": dict(zip(NAMES, p.tolist(), strict=True)),
           "one_sigma": dict(zip(NAMES, err.tolist(), strict=True)), "residual_rms_m": {"today": rms[0],
                                                                                         "fitted": rms[1]},
           "noise": noise}
    if args.run is not None and (args.run / "map_smoothed.csv").exists():
        args.map, args.trajectory = args.run / "map_smoothed.csv", args.run / "trajectory_smoothed.tum"
        lm = read_map(args.map)
    elif args.run is not None:
        args.map, args.trajectory = args.run / "run.mcap", args.run / "best_path.tum"
        if not args.trajectory.exists():
            raise SystemExit(f"{args.trajectory}: missing; make the run with --set output.best_path=true")
        lm = run_map(args.run)
    elif args.map is not None and args.trajectory is not None:
        lm = read_map(args.map)
    else:
        lm = None
        print("trees: not fitted (stage 2 needs --map and --trajectory, slamcore smooth's, or --run RUN_DIR)")
    if lm is not None and not len(lm):
        raise SystemExit(f"fit_victoria_park: {args.map} holds no landmarks (a Victoria Park run's map is needed)")
    if lm is not None:
        out["trees"] = {"map": str(args.map), "trajectory": str(args.trajectory), "landmarks": len(lm),
                        **fit_trees(src, lm, read_tum(args.trajectory), args.gate)}
        tr = out["trees"]
        print(f"trees, re-observed in {args.map} ({len(lm)} landmarks) along {args.trajectory}: {tr['matched']} "
              f"of {tr['detections']} detections within {args.gate:g} m")
        for name in ("range_m", "bearing_rad"):
            print(f"  {name}: std {tr[name]['std']:.4f}, robust std {tr[name]['robust_std']:.4f}, median "
                  f"{tr[name]['median']:+.4f}  (configs: sigma_range 1.0 m, sigma_bearing 4 deg = 0.0698 rad)")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
