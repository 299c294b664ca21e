"""`slamcore smooth`: the factor graph of a run on the filter's own associations, solved at once (GTSAM, the
`[smooth]` extra; docs/architecture.md, "The smoother on the filter's associations").

A pose a step, a point a landmark id of /slam/association_ids; odometry factors from the logged controls through
the run's motion model (FB1's mean and covariance), bearing-range factors of the sensor's pose with the run's
measurement noise under a Huber kernel, a prior on the initial pose; Levenberg-Marquardt from the filter's
trajectory. The core names no sensor: a measurement model that says it is bearing-range (`bearing_range_mount`,
its mount on the vehicle) is taken.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from slamcore import metrics
from slamcore.errors import ConfigError, RunError, install_hint
from slamcore.models.base import MeasurementModel, MotionModel

#: std added to each odometry factor (x, y [m], theta [rad]): a nonholonomic model's covariance is singular
ODOMETRY_FLOOR = (1e-3, 1e-3, 1e-4)
PRIOR_STD = (1e-4, 1e-4, 1e-5)  # the initial pose: the filter starts there, so the graph's gauge is the run's
HUBER_K = 1.345
FAR = 100.0  # a smoothed pose this many times the filter trajectory's extent from the filter's: diverged
SMOOTHER_SECTIONS = ("motion", "measurement")  # the config the smoother reads (`--set`): its models
USED = ("matched", "new")  # the statuses that give a measurement factor (gated and ignored ones give none)


def gtsam_module() -> Any:
    """The gtsam package, or one line saying how to install it (ConfigError, exit 2)."""
    try:
        import gtsam
    except ImportError:
        raise ConfigError(f"slamcore smooth needs GTSAM: {install_hint('smooth')}") from None
    return gtsam


def relative_motion(motion: MotionModel, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose change (dx, dy, dtheta) of one step's readings u (n, 3) in the step's start frame, and its
    covariance there: FB1's noise-free mean and closed-form covariance (`slamcore.reference.predict`) from a
    start heading of 0."""
    u = np.asarray(u, float).reshape(-1, 3)
    if not len(u):
        return np.zeros(3), np.zeros((3, 3))
    var = motion.control_std(u) ** 2  # (n, 2)
    ds, dth = motion.displacement(u)
    J = motion.displacement_jacobian(u)  # (n, 2, 2)
    a = np.cumsum(dth) - 0.5 * dth
    c, s = np.cos(a), np.sin(a)
    sx, sy = ds * c, ds * s
    A = -(np.cumsum(sy[::-1])[::-1] - sy)  # the later readings' shears (predict.py)
    B = np.cumsum(sx[::-1])[::-1] - sx
    h = 0.5 * ds
    W = np.zeros((len(u), 3, 2))  # d(dx, dy, dtheta) / d(delta_s, delta_theta) of each reading
    W[:, 0, 0], W[:, 0, 1] = c, -h * s + A
    W[:, 1, 0], W[:, 1, 1] = s, h * c + B
    W[:, 2, 1] = 1.0
    V = W @ J  # (n, 3, 2): d / d(u1, u2)
    cov = np.einsum("nik,nk,njk->ij", V, var, V)
    return np.array([sx.sum(), sy.sum(), dth.sum()]), cov


@dataclass
class RunInputs:
    """What the smoother reads of a run: per step its time, controls, observations, logged associations and the
    filter's pose, with the truth where the log holds it."""

    t: np.ndarray  # (N,)
    controls: list[np.ndarray]
    z: list[np.ndarray]
    ids: list[np.ndarray]
    status: list[tuple[str, ...]]
    filter_poses: np.ndarray  # (N, 3), the filter's estimate after each step
    initial_pose: np.ndarray
    truth: np.ndarray | None  # (N, 3)


@dataclass
class Solution:
    """The smoothed poses (N, 3) at the steps, the smoothed landmarks by id, and the solve's figures."""

    poses: np.ndarray
    landmark_ids: np.ndarray
    landmarks: np.ndarray
    info: dict[str, Any]


def _odometry_factor(gtsam: Any, i: int, j: int, mean: np.ndarray, cov: np.ndarray, mount: Any) -> Any:
    """BetweenFactorPose2 S(i) -> S(j) of the sensor's poses S = X o mount: the vehicle's step D is the sensor's
    mount^-1 D mount. GTSAM's error is in the end's tangent, so the start-frame covariance is turned by the step's
    heading change, then carried to the sensor's frame by the mount's adjoint (exact: the mount is rigid)."""
    c, s = np.cos(mean[2]), np.sin(mean[2])
    Rt = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    Ad = mount.inverse().AdjointMap()
    C = Ad @ (Rt @ cov @ Rt.T + np.diag(np.square(ODOMETRY_FLOOR))) @ Ad.T
    X = gtsam.symbol_shorthand.X
    step = mount.inverse().compose(gtsam.Pose2(*mean)).compose(mount)
    return gtsam.BetweenFactorPose2(X(i), X(j), step, gtsam.noiseModel.Gaussian.Covariance(C))


def mount_of(measurement: MeasurementModel, where: str) -> tuple[float, float, float]:
    """The sensor's mount of a bearing-range model (`bearing_range_mount`). One line (ConfigError) for another:
    the camera's inverse-depth landmarks are anchored to a pose and live in 3-D, which needs another
    parametrisation of the graph than 2-D points seen from a pose."""
    mount = measurement.bearing_range_mount()
    if mount is None:
        raise ConfigError(f"{where}: a run of the '{measurement.name}' measurement model; slamcore smooth supports "
                          "range-bearing sensors (2-D point landmarks), not anchored or 3-D landmarks such as the "
                          "camera's")
    return mount


def build_graph(run: RunInputs, motion: MotionModel, measurement: MeasurementModel) -> tuple[Any, Any, dict]:
    """The graph over the sensor's poses S(k) = X(k) o mount (S(0) the initial pose's, S(k + 1) after step k) and
    the landmarks L(id), its initial values (the filter's poses; a landmark at its first used observation, the
    model's `initialize`) and its size (with the landmark ids, `ids`)."""
    gtsam = gtsam_module()
    X, L = gtsam.symbol_shorthand.X, gtsam.symbol_shorthand.L
    mount = gtsam.Pose2(*mount_of(measurement, "the run"))
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    start = gtsam.Pose2(*run.initial_pose).compose(mount)
    Ad = mount.inverse().AdjointMap()
    prior = Ad @ np.diag(np.square(PRIOR_STD)) @ Ad.T
    g.add(gtsam.PriorFactorPose2(X(0), start, gtsam.noiseModel.Gaussian.Covariance(prior)))
    v.insert(X(0), start)
    Q = np.asarray(measurement.Q, float)[::-1, ::-1]  # (range, bearing) -> GTSAM's (bearing, range)
    noise = gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(HUBER_K),
                                           gtsam.noiseModel.Gaussian.Covariance(Q))
    seen: set[int] = set()
    n_meas = 0
    for k in range(len(run.t)):
        g.add(_odometry_factor(gtsam, k, k + 1, *relative_motion(motion, run.controls[k]), mount))
        pose = run.filter_poses[k]
        v.insert(X(k + 1), gtsam.Pose2(*pose).compose(mount))
        for z, lm_id, status in zip(run.z[k], run.ids[k], run.status[k], strict=True):
            if status not in USED or lm_id < 0:
                continue
            lm_id = int(lm_id)
            g.add(gtsam.BearingRangeFactor2D(X(k + 1), L(lm_id), gtsam.Rot2(float(z[1])), float(z[0]), noise))
            n_meas += 1
            if lm_id not in seen:
                seen.add(lm_id)
                v.insert(L(lm_id), gtsam.Point2(*measurement.initialize(pose, np.asarray(z, float))[0][:2]))
    # poses: the steps', as trajectory_smoothed.tum holds them (the graph holds the initial pose's besides)
    return g, v, {"poses": len(run.t), "landmarks": len(seen), "measurements": n_meas, "ids": seen}


def solve(run: RunInputs, motion: MotionModel, measurement: MeasurementModel, max_iterations: int = 300) -> Solution:
    """Levenberg-Marquardt on the run's graph from the filter's estimate; the vehicle's poses after each step."""
    gtsam = gtsam_module()
    X, L = gtsam.symbol_shorthand.X, gtsam.symbol_shorthand.L
    begin = time.perf_counter()
    g, v, size = build_graph(run, motion, measurement)
    seen = size.pop("ids")
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    params.setRelativeErrorTol(1e-7)
    params.setAbsoluteErrorTol(1e-7)
    optimizer = gtsam.LevenbergMarquardtOptimizer(g, v, params)
    try:
        res = optimizer.optimize()
    except RuntimeError as exc:  # an indeterminant system: a landmark or pose the factors do not fix
        raise RunError(f"the run's graph has no unique solution ({' '.join(str(exc).split())[:160]})") from None
    unmount = gtsam.Pose2(*measurement.bearing_range_mount()).inverse()
    vehicle = [res.atPose2(X(k + 1)).compose(unmount) for k in range(len(run.t))]
    poses = np.array([[p.x(), p.y(), p.theta()] for p in vehicle]).reshape(-1, 3)
    ids = np.array(sorted(seen), np.int64)
    lms = np.array([np.asarray(res.atPoint2(L(int(i))), float) for i in ids]).reshape(-1, 2)
    info = {**size, "iterations": int(optimizer.iterations()), "initial_error": float(g.error(v)),
            "final_error": float(g.error(res)), "solve_s": time.perf_counter() - begin}
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(lms))):
        raise RunError("the smoothed solution is not finite; the run's associations or models do not hold")
    return Solution(poses, ids, lms, info)


def trajectory_figures(t: np.ndarray, est: np.ndarray, truth: np.ndarray | None, log: Any) -> dict[str, Any]:
    """ATE and SE(2)-aligned ATE against the run's truth as the run scores it: the per-step ground truth, else the
    reference (GPS) at its own times (`slamcore.evaluate.reference_accuracy`; `ate_rmse_m` aligned too where the
    reference is in its own frame, `ate_aligned`, as in summary.json); the alignment found."""
    if truth is not None and len(est) >= 2:
        T = metrics.align_se2(est, truth)
        return {"ate_rmse_m": metrics.ate_rmse(est, truth), "ate_aligned": False,
                "ate_se2_aligned_rmse_m": metrics.ate_rmse(metrics.apply_se2(T, est), truth), "alignment": T}
    ref = log.source.get("reference")
    if ref is not None and len(est) >= 2:
        from slamcore.evaluate import reference_accuracy

        a = np.asarray(ref, float).reshape(-1, 3)
        point = tuple(float(x) for x in log.source.get("reference_point", (0.0, 0.0)))
        align = bool(log.source.get("align_reference", False))
        found, _, T = reference_accuracy(t, est, est, (a[:, 0], a[:, 1:3]), align, point)
        if found:
            return {"ate_rmse_m": found["ate_rmse_m"], "ate_aligned": align,
                    "ate_se2_aligned_rmse_m": found.get("ate_se2_aligned_rmse_m"), "alignment": T}
    return {"ate_rmse_m": None, "ate_aligned": False, "ate_se2_aligned_rmse_m": None, "alignment": None}


def map_figures(ids: np.ndarray, lms: np.ndarray, log: Any, by_id: bool, T: np.ndarray | None) -> dict[str, Any]:
    """The smoothed map's RMSE against the survey (by id under known association, else by position), unaligned
    and after the trajectory's SE(2) alignment; empty where the source has no survey."""
    if log.landmarks is None or not len(lms):
        return {}
    true_ids = log.source.get("landmark_ids", list(range(len(log.landmarks))))
    true_ids = None if true_ids is None else np.asarray(true_ids)
    moved = None if T is None else metrics.apply_se2(T, np.column_stack([lms, np.zeros(len(lms))]))[:, :2]
    rmse, n = metrics.map_rmse(ids, lms, true_ids, log.landmarks, by_id=by_id, match_at=moved)
    out = {"map_rmse_m": None if n == 0 else rmse, "map_landmarks": n}
    if moved is not None:
        aligned, _ = metrics.map_rmse(ids, moved, true_ids, log.landmarks, by_id=by_id, match_at=moved)
        out["map_se2_aligned_rmse_m"] = None if not np.isfinite(aligned) else aligned
    return out


def relation_figures(t: np.ndarray, poses: np.ndarray, relations: np.ndarray | None) -> dict[str, Any]:
    """The mean translational [m] and rotational [deg] relation errors (Kuemmerle et al. 2009,
    `metrics.relations_errors`) of a trajectory and how many relations lie in its span; empty without
    relations."""
    if relations is None:
        return {}
    trans, rot = metrics.relations_errors(t, poses, relations)
    if not len(trans):
        return {"rel_trans_m": None, "rel_rot_deg": None, "relations": 0}
    return {"rel_trans_m": float(trans.mean()), "rel_rot_deg": float(np.rad2deg(rot).mean()), "relations": len(trans)}


def check_solution(sol: Solution, filter_poses: np.ndarray) -> None:
    """Refuse (RunError, exit 1) a solution that is no result: Levenberg-Marquardt did not lower the graph's error,
    or the smoothed poses lie farther from the filter's than FAR times the filter trajectory's extent (a diverged
    solve: an ATE of 1e11 m is not a figure)."""
    info = sol.info
    if info["initial_error"] > 0 and not info["final_error"] < info["initial_error"]:
        raise RunError(f"the smoother made no progress (graph error {info['initial_error']:.6g} at the filter's "
                       f"estimate, {info['final_error']:.6g} after {info['iterations']} iterations); the run's "
                       "associations or models do not hold, so there is no smoothed figure")
    xy = filter_poses[:, :2]
    extent = max(float(np.ptp(xy, axis=0).max()) if len(xy) else 0.0, 1.0)
    off = float(np.abs(sol.poses[:, :2] - xy).max()) if len(xy) else 0.0
    if off > FAR * extent:
        raise RunError(f"the smoothed trajectory diverged ({off:.3g} m from the filter's, whose extent is "
                       f"{extent:.3g} m); the run's associations or models do not hold, so there is no smoothed "
                       "figure")


def _clean(fields: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in fields.items() if k != "alignment"}


def smoothed_block(run: RunInputs, sol: Solution, log: Any, by_id: bool,
                   relations: np.ndarray | None = None) -> dict[str, Any]:
    """summary.json's `smoothed` block (`SMOOTHED_FIELDS`): the smoothed figures, the filter's the same way, the
    solve's."""
    smoothed = trajectory_figures(run.t, sol.poses, run.truth, log)
    filt = trajectory_figures(run.t, run.filter_poses, run.truth, log)
    return {**_clean(smoothed), **map_figures(sol.landmark_ids, sol.landmarks, log, by_id, smoothed["alignment"]),
            **relation_figures(run.t, sol.poses, relations),
            "filter": {**_clean(filt), **relation_figures(run.t, run.filter_poses, relations)}, **sol.info}


OUTPUTS = ("trajectory_smoothed.tum", "map_smoothed.csv", "summary.json")


def read_summary(run_dir: Path) -> dict[str, Any]:
    """The run's summary.json as a mapping ({} where there is none); one line (ConfigError, exit 2) for a damaged
    one, before anything is written."""
    path = run_dir / "summary.json"
    if not path.is_file():
        return {}
    try:
        summary = json.loads(path.read_text())
    except (ValueError, OSError) as exc:
        raise ConfigError(f"{path}: not a summary slamcore wrote ({type(exc).__name__}: {str(exc)[:80]}); restore "
                          "it or move it away, then smooth again") from None
    if not isinstance(summary, dict):
        raise ConfigError(f"{path}: not a summary slamcore wrote (a JSON {type(summary).__name__}, not an object); "
                          "restore it or move it away, then smooth again")
    return summary


def check_outputs(run_dir: Path) -> None:
    """Refuse (one line, exit 2) before any work an output that is a link, not a regular file, or a file the
    folder's manifest does not list as slamcore's (`slamcore.outdir`, rule 1: nothing not slamcore's is replaced,
    truncated or followed)."""
    from slamcore.outdir import RUN_MARK, check_output_file, in_marked

    for name in OUTPUTS:
        check_output_file(run_dir / name, in_marked(RUN_MARK), [run_dir / "run.mcap", run_dir / "trajectory.tum"],
                          "RUN_DIR")


def write_outputs(run_dir: Path, run: RunInputs, sol: Solution, summary: dict[str, Any]) -> None:
    """trajectory_smoothed.tum, map_smoothed.csv (id, x, y) and summary.json (`summary`, with its `smoothed`
    block), each through `slamcore.outdir.write_output`: atomic, never through a link, added to the folder's
    manifest."""
    from slamcore.outdir import RUN_MARK, in_marked, write_output

    kind, inputs = in_marked(RUN_MARK), [run_dir / "run.mcap", run_dir / "trajectory.tum"]
    tum = "".join(metrics.pose_to_tum_row(float(t), p) + "\n" for t, p in zip(run.t, sol.poses, strict=True))
    write_output(run_dir / OUTPUTS[0], kind, "# slamcore smooth: the run's graph on its own associations\n" + tum,
                 inputs, "RUN_DIR")
    rows = "".join(f"{int(i)},{x:.9f},{y:.9f}\n" for i, (x, y) in zip(sol.landmark_ids, sol.landmarks, strict=True))
    write_output(run_dir / OUTPUTS[1], kind, "id,x,y\n" + rows, inputs, "RUN_DIR")
    write_output(run_dir / OUTPUTS[2], kind, json.dumps(summary, indent=2) + "\n", inputs, "RUN_DIR")


def load_run(run_dir: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> tuple[RunInputs, Any, Any]:
    """A run's inputs, logged associations and estimate (run.mcap, trajectory.tum), its recorded config (with
    `overrides`, `key.path=value`, for the smoother's models: `measurement.sigma_bearing_deg=0.5`) and log; one
    line (ConfigError) for a folder that is not a run's, a log without association ids, or a camera run."""
    from slamcore.config import apply_override, parse_config
    from slamcore.record.reader import association_ids, read_log

    d = Path(run_dir)
    mcap, tum = d / "run.mcap", d / "trajectory.tum"
    if not d.is_dir() or not mcap.is_file() or not tum.is_file():
        raise ConfigError(f"{d}: not a run's folder (it needs run.mcap and trajectory.tum, as `slamcore run --out "
                          "DIR` writes them; a sweep keeps run.mcap with --keep-logs)")
    log = read_log(mcap)
    if not log.config_yaml:
        raise ConfigError(f"{mcap}: records no config (an import?); smooth a run's folder")
    data = log.config()
    data["source"] = {"kind": "mcap", "path": str(mcap)}
    cfg = parse_config(data, f"{mcap} (recorded config)")
    for assignment in overrides:
        key, sep, _ = assignment.partition("=")
        key = key.strip()
        if not sep:
            raise ConfigError(f"--set {assignment}: expected KEY=VALUE (measurement.sigma_bearing_deg=0.5)")
        if key.split(".")[0] not in SMOOTHER_SECTIONS or "." not in key:
            raise ConfigError(f"--set {key}: the smoother uses only the run's models; change a key of "
                              f"{' or '.join(s + '.*' for s in SMOOTHER_SECTIONS)} (the filter's and the source's "
                              "settings are the run's: `slamcore replay` re-runs with others)")
        apply_override(data, assignment)
        cfg = parse_config(data, f"--set {key}")
    mount_of(cfg.measurement, str(mcap))
    assoc = {a.step: a for a in association_ids(mcap)}
    try:
        t_est, est = metrics.read_tum(tum)
    except RunError as exc:  # the run's own file, damaged: bad input to smooth (exit 2)
        raise ConfigError(f"{exc}; {tum.name} is the run's and was changed since: restore it or run again") from None
    steps = list(log.steps())
    if len(steps) != len(est) or len(assoc) != len(steps):
        raise ConfigError(f"{d}: {len(steps)} steps in run.mcap, {len(est)} poses in trajectory.tum and {len(assoc)} "
                          "steps of association ids; the files are not of one whole run")
    empty = (np.zeros(0, np.int64), ())
    pairs = [(a.ids, a.status) if (a := assoc.get(k)) is not None else empty for k in range(len(steps))]
    truth = [s.truth for s in steps]
    has_truth = all(x is not None for x in truth)
    run = RunInputs(np.array([s.t for s in steps]), [s.controls for s in steps], [s.z for s in steps],
                    [p[0] for p in pairs], [p[1] for p in pairs], est, log.initial_pose,
                    np.array(truth, float).reshape(-1, 3) if has_truth and steps else None)
    return run, log, cfg


def smooth_run(run_dir: str | Path, overrides: list[str] | tuple[str, ...] = (),
               relations: str | Path | None = None) -> dict[str, Any]:
    """Smooth the run in `run_dir` (its recorded models, with `overrides`; scored on a `relations` file too, for
    a source without a ground-truth trajectory such as ACES): writes its outputs (`write_outputs`) and returns the
    `smoothed` block. Every input is checked before anything is written."""
    run, log, cfg = load_run(run_dir, overrides)
    d = Path(run_dir)
    check_outputs(d)  # (first: summary.json is read only once it is known not to be a link)
    summary = read_summary(d)
    try:
        rel = None if relations is None else metrics.read_relations(relations)
    except RunError as exc:  # a damaged input: exit 2
        raise ConfigError(str(exc)) from None
    gtsam_module()  # the one line before any work when GTSAM is missing
    sol = solve(run, cfg.motion, cfg.measurement)
    check_solution(sol, run.filter_poses)
    block = {**smoothed_block(run, sol, log, cfg.filter.association.method == "known", rel),
             "overrides": list(overrides)}
    write_outputs(d, run, sol, {**summary, "smoothed": block})
    return block
