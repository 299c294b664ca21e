"""One run: config -> source -> scheduler -> outputs (trajectory.tum, groundtruth.tum, summary.json, plot)."""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from slamcore import metrics
from slamcore.backend import Backend, FilterSpec
from slamcore.blocks import BLOCK_NAMES, StepInputs
from slamcore.config import RunConfig, describe_validation_error, dump_config
from slamcore.errors import ConfigError, RunError
from slamcore.metrics import apply_se2, ate_rmse, invert_se2, map_rmse, pose_to_tum_row, reference_errors, write_tum
from slamcore.models.camera import Camera
from slamcore.models.motion import integrate
from slamcore.plugins import Registry, get_registry
from slamcore.scheduler import Scheduler
from slamcore.sensor import RenderedTruth, Sensor, best_particle_prediction
from slamcore.sources import Source
from slamcore.state import FREE, ParticleSet


def build_spec(cfg: RunConfig) -> FilterSpec:
    f = cfg.filter
    return FilterSpec(
        particles=f.particles, capacity=f.map_capacity, motion=cfg.motion, measurement=cfg.measurement,
        seed=cfg.seed, association=f.association.method, new_landmark_p=f.association.new_landmark_p,
        existence_initial=f.existence_initial, existence_miss=f.existence_miss,
        gate_chi2=f.association.gate_chi2, descriptor_gate=f.association.descriptor_gate, map_full=f.map_full,
        resampling=f.resampling.scheme,
        resampling_threshold=f.resampling.threshold,
    )


def build_backends(cfg: RunConfig, registry: Registry) -> dict[str, Backend]:
    """One backend instance per backend name, assigned to every block; refuses unknown or unavailable ones."""
    options = {}  # every section is checked, those of backends this run leaves unused too
    for name, section in cfg.backends.options.items():
        try:
            cls = registry.backend(name)
        except ConfigError as exc:
            raise ConfigError(f"backends.options.{name}: {exc}") from None
        options[name] = cls.parse_options(section)
    instances: dict[str, Backend] = {}
    assignment: dict[str, Backend] = {}
    for block in BLOCK_NAMES:
        name = cfg.backends.for_block(block)
        key = "default" if getattr(cfg.backends, block) is None else block
        try:
            cls = registry.backend(name)
        except ConfigError as exc:
            raise ConfigError(f"backends.{key}: {exc}") from None
        if block not in cls.blocks:
            raise ConfigError(f"backends.{key}: backend '{name}' does not implement {block} "
                              f"(it implements: {', '.join(sorted(cls.blocks))})")
        if name not in instances:
            avail = cls.availability()
            if not avail.ok:
                raise ConfigError(f"backends.{key}: backend '{name}' cannot run here: {avail.reason}")
            instances[name] = cls(options.get(name))
        assignment[block] = instances[name]
    return assignment


def _plugin_options(cls: type, section: Any, prefix: str) -> Any:
    """A plugin's `Options` validated from its config section, errors as one line naming the key."""
    try:
        return cls.Options.model_validate(section.model_dump())
    except ValidationError as exc:
        raise ConfigError(f"config: {describe_validation_error(exc, prefix, cls.Options)}") from None


def open_source(cfg: RunConfig, registry: Registry) -> Source:
    cls = registry.source(cfg.source.kind)
    return cls(_plugin_options(cls, cfg.source, "source."), cfg)


def open_sensor(cfg: RunConfig, registry: Registry) -> Sensor | None:
    if cfg.sensor.kind == "none":
        return None
    cls = registry.sensor(cfg.sensor.kind)
    return cls(_plugin_options(cls, cfg.sensor, "sensor."), cfg)


def check_step(k: int, t: float, last_t: float, controls: np.ndarray, z: np.ndarray) -> None:
    if not np.isfinite(t) or t < last_t:
        raise RunError(f"step {k}: time {t} is before the previous step's {last_t}; sort the input by time")
    if not np.all(np.isfinite(controls)):
        raise RunError(f"step {k} (t={t:.3f}): NaN or infinite odometry; clean the input or drop those readings")
    if not np.all(np.isfinite(z)):
        raise RunError(f"step {k} (t={t:.3f}): NaN or infinite observation; clean the input or drop it")


@dataclass
class RunResult:
    times: np.ndarray
    estimate: np.ndarray
    truth: np.ndarray | None
    dead_reckoning: np.ndarray
    summary: dict[str, Any]
    state: ParticleSet
    scheduler: Scheduler
    true_landmarks: np.ndarray | None
    interrupted: bool = False
    error: str | None = None
    extras: dict[str, Any] = field(default_factory=dict)


class _Progress:
    """A rich progress bar that appears only once a run has taken more than a second."""

    def __init__(self, enabled: bool, total: int | None):
        self.enabled, self.total = enabled, total
        self.t0 = time.perf_counter()
        self.bar = None
        self.task = None

    def update(self, done: int) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            if time.perf_counter() - self.t0 < 1.0:
                return
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("FastSLAM 2.0"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                                transient=True)
            self.bar.start()
            self.task = self.bar.add_task("run", total=self.total)
        self.bar.update(self.task, completed=done)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def median_ms(values: list[float]) -> float:
    return float(np.median(values) * 1e3) if values else 0.0


def run(cfg: RunConfig, out: str | Path | None = None, progress: bool | None = None,
        registry: Registry | None = None) -> RunResult:
    """Run FastSLAM 2.0 as configured. With `out`, write the run's files there (also after a failure)."""
    registry = registry or get_registry()
    spec = build_spec(cfg)
    assignment = build_backends(cfg, registry)
    source = open_source(cfg, registry)
    sensor = open_sensor(cfg, registry)
    rendered = RenderedTruth()
    out_dir = Path(out) if out is not None else None
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "config.yaml").write_text(dump_config(cfg))
    state = ParticleSet(spec.particles, spec.capacity, spec.dim, anchor_dim=spec.anchor_dim, desc_dim=spec.desc_dim)
    start = source.initial_pose()
    state.set_initial_pose(start)
    sched = Scheduler(spec, assignment, state, sync=cfg.backends.sync)
    recorder = None
    if out_dir is not None and cfg.output.mcap:
        from slamcore import __version__
        from slamcore.record.writer import RunRecorder, source_metadata

        recorder = RunRecorder(out_dir / "run.mcap", dump_config(cfg), cfg.output, source_metadata(cfg, source),
                               __version__, camera=cfg.measurement if isinstance(cfg.measurement, Camera) else None)
    known = [n for n in (cfg.steps, getattr(source.options, "steps", None)) if n]
    total = min(known) if known else None
    if progress is None:
        progress = cfg.output.progress if cfg.output.progress is not None else sys.stderr.isatty()
    bar = _Progress(bool(progress), total)
    history = PathHistory() if cfg.output.best_path else None
    times, est, truth, dr = [], [], [], []
    dr_pose = start.copy()
    # written step by step, so that a run that fails or is interrupted keeps what it estimated
    tum = open(out_dir / "trajectory.tum", "w") if out_dir is not None else None  # noqa: SIM115
    interrupted, error = False, None
    resamples = drops = observations = 0
    t_wall = time.perf_counter()
    last_t = -np.inf
    try:
        for k, step in enumerate(source.steps()):
            if cfg.steps is not None and k >= cfg.steps:
                break
            controls = np.asarray(step.controls, float).reshape(-1, 3)
            z = np.asarray(step.z, float).reshape(-1, spec.measurement.obs_dim)
            check_step(k, step.t, last_t, controls, z)
            last_t = step.t
            observations += z.shape[0]
            inputs = StepInputs(k, step.t, controls, z, step.ids, step.desc)
            seen = None
            if sensor is not None:  # after FB1, the sensor turns the step's image or scans into observations
                def observe(inputs, step=step):
                    nonlocal seen
                    seen = sensor.observe(step, lambda: best_particle_prediction(sched))
                    return replace(inputs, z=seen.z, ids=seen.ids, desc=seen.descriptors)
            outs = sched.step(inputs, observe if sensor is not None else None)
            inputs = sched.inputs
            observations += inputs.K if sensor is not None else 0
            if seen is not None and step.points is not None:
                rendered.update(step.points, seen)
            if recorder is not None:
                recorder.inputs(inputs, step.truth, step.scans, step.image, seen)
            resamples += bool(outs.get("resampled"))
            drops += int(outs.get("map_drops", 0))
            pose = sched.estimate()
            if history is not None:
                f = sched.fetch("pose", "ancestor")
                history.add(f["pose"], f["ancestor"])
            dr_pose = integrate(dr_pose, *cfg.motion.displacement(controls))
            times.append(step.t)
            est.append(pose)
            dr.append(dr_pose.copy())
            if step.truth is not None:
                truth.append(np.asarray(step.truth, float))
            if tum is not None:
                tum.write(pose_to_tum_row(step.t, pose) + "\n")
            if recorder is not None:
                recorder.outputs(inputs, pose, sched, outs)
            bar.update(k + 1)
    except KeyboardInterrupt:
        interrupted = True
    except RunError as exc:
        error = str(exc)
    finally:
        bar.close()
        if tum is not None:
            tum.close()
    wall = time.perf_counter() - t_wall
    t_arr = np.array(times)
    est_arr = np.array(est).reshape(-1, 3)
    dr_arr = np.array(dr).reshape(-1, 3)
    truth_arr = np.array(truth).reshape(-1, 3) if truth and len(truth) == len(est) else None
    summary = make_summary(cfg, sched, est_arr, truth_arr, dr_arr, wall, resamples, drops)
    extras: dict[str, Any] = {"observations": observations}
    best = None
    if history is not None and history.poses:
        best = history.path(int(np.argmax(sched.fetch("log_weight")["log_weight"])))
        extras["best_path"] = best
        if truth_arr is not None:
            summary["best_path_ate_rmse_m"] = ate_rmse(best, truth_arr)
    ref = source.reference()
    if ref is not None and len(est_arr) > 1:
        fields, drawn = reference_accuracy(t_arr, est_arr, dr_arr, ref, source.align_reference,
                                           source.reference_point)
        summary.update(fields)
        if drawn is not None:
            extras["reference"] = drawn
        if best is not None and fields:
            best_fields, _ = reference_accuracy(t_arr, best, dr_arr, ref, source.align_reference,
                                                source.reference_point)
            summary["best_path_ate_rmse_m"] = best_fields["ate_rmse_m"]
    true_lm, true_ids = source.landmarks(), source.landmark_ids()
    if rendered.points:
        true_ids, true_lm = rendered.landmarks()
        summary["matches"] = rendered.matches
        summary["matches_correct"] = rendered.correct / rendered.matches if rendered.matches else float("nan")
    if true_lm is not None and len(est_arr):
        sched.fetch("lm_mean", "lm_cov", "lm_anchor", "lm_id", "lm_exist", "log_weight")
        mean, _, ids = state.best_points(spec.measurement)
        summary["map_rmse_m"], summary["map_landmarks"] = map_rmse(ids, mean, true_ids, true_lm)
        summary.update(well_seen_accuracy(state, spec, mean, ids, true_ids, true_lm))
    if interrupted:
        summary["interrupted"] = True
    if error:
        summary["error"] = error
    result = RunResult(t_arr, est_arr, truth_arr, dr_arr, summary, state, sched, true_lm,
                       interrupted, error, extras)
    if recorder is not None:
        recorder.close(summary, sched)
    if out_dir is not None:
        write_outputs(result, out_dir, cfg)
    sched.close()
    if error:
        raise RunError(error + (f" (the {len(times)} steps before it are in {out_dir})" if out_dir else ""))
    return result


class PathHistory:
    """Every particle's pose and FB5 ancestor per step, to follow the final best particle back to the start: its
    path is one consistent hypothesis, where the weighted mean of the poses jumps when the particles disagree."""

    def __init__(self) -> None:
        self.poses: list[np.ndarray] = []
        self.ancestors: list[np.ndarray] = []

    def add(self, pose: np.ndarray, ancestor: np.ndarray) -> None:
        self.poses.append(np.array(pose, float, copy=True))
        self.ancestors.append(np.array(ancestor, np.int64, copy=True))

    def path(self, particle: int) -> np.ndarray:
        """The path (steps, 3) of `particle` after the last step."""
        out = np.zeros((len(self.poses), 3))
        for k in range(len(self.poses) - 1, -1, -1):
            out[k] = self.poses[k][particle]
            particle = int(self.ancestors[k][particle])
        return out


def reference_accuracy(t: np.ndarray, est: np.ndarray, dr: np.ndarray, ref: tuple[np.ndarray, np.ndarray],
                       align: bool, point: tuple[float, float] = (0.0, 0.0)
                       ) -> tuple[dict[str, Any], tuple[np.ndarray, np.ndarray] | None]:
    """ATE of the estimate and of dead reckoning against a reference sampled at its own times (GPS) that measures
    the vehicle-fixed `point`, and the reference in the estimate's frame for drawing."""
    t_ref, xy_ref = ref
    err, T = reference_errors(t, metrics.body_point(est, point), t_ref, xy_ref, align)
    dr_err, _ = reference_errors(t, metrics.body_point(dr, point), t_ref, xy_ref, align)
    if not len(err):
        return {}, None
    fields = {"ate_rmse_m": float(np.sqrt(np.mean(np.sum(err**2, 1)))),
              "dead_reckoning_ate_rmse_m": float(np.sqrt(np.mean(np.sum(dr_err**2, 1)))),
              "ate_aligned": align}
    xy = np.column_stack([xy_ref, np.zeros(len(t_ref))])
    if T is not None:
        xy = apply_se2(invert_se2(T), xy)
    return fields, (t_ref, xy)


WELL_SEEN = 10  # observations
WITHIN_M = 0.2


def well_seen_accuracy(state: ParticleSet, spec: FilterSpec, points: np.ndarray, ids: np.ndarray,
                       true_ids: np.ndarray, true_lm: np.ndarray) -> dict[str, Any]:
    """How many of the best particle's landmarks were observed more than WELL_SEEN times (its existence counter
    counts them), and which share of those lies within WITHIN_M of the true landmark (matched by id)."""
    m = int(np.argmax(state["log_weight"]))
    exist = state["lm_exist"][m][state["lm_id"][m] != FREE]
    err = metrics.map_errors(ids, points, true_ids, true_lm)
    well = (exist - spec.existence_initial + 1 > WELL_SEEN) & np.isfinite(err)
    if not well.any():
        return {}
    return {"map_well_seen": int(well.sum()), "map_well_seen_within_0.2m": float(np.mean(err[well] <= WITHIN_M))}


def make_summary(cfg, sched: Scheduler, est, truth, dr, wall, resamples, drops) -> dict[str, Any]:
    stats = sched.stats
    summary: dict[str, Any] = {
        "steps": int(len(est)),
        "particles": cfg.filter.particles,
        "backends": {b: cfg.backends.for_block(b) for b in BLOCK_NAMES},
        "seed": cfg.seed,
    }
    if truth is not None and len(est):
        summary["ate_rmse_m"] = ate_rmse(est, truth)
        summary["dead_reckoning_ate_rmse_m"] = ate_rmse(dr, truth)
        if len(est) >= 2:  # the trajectory's shape error, without the error of its frame
            summary["ate_se2_aligned_rmse_m"] = ate_rmse(apply_se2(metrics.align_se2(est, truth), est), truth)
    summary["block_ms"] = {b: median_ms(stats[b].compute_s) for b in BLOCK_NAMES}
    summary["transfer_ms"] = {b: median_ms(stats[b].transfer_s) for b in [*BLOCK_NAMES, "estimate"]}
    per_block = {b: int(sum(stats[b].transfer_bytes)) for b in [*BLOCK_NAMES, "estimate"]}
    summary["transfer_bytes"] = sum(per_block.values())
    summary["transfer_bytes_by_block"] = per_block
    summary["max_jump_m"] = metrics.max_jump(est, dr)
    summary["resamples"] = resamples
    summary["map_drops"] = drops
    summary["wall_s"] = wall
    return summary


def write_outputs(result: RunResult, out_dir: Path, cfg: RunConfig) -> None:
    truth = result.truth
    if truth is not None:
        write_tum(out_dir / "groundtruth.tum", result.times, truth)
    elif "reference" in result.extras:
        t_ref, truth = result.extras["reference"]
        write_tum(out_dir / "groundtruth.tum", t_ref, truth)
    write_tum(out_dir / "dead_reckoning.tum", result.times, result.dead_reckoning)
    if "best_path" in result.extras:
        write_tum(out_dir / "best_path.tum", result.times, result.extras["best_path"])
    (out_dir / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")
    if cfg.output.plot and len(result.estimate):
        from slamcore.plot import plot_run

        sched = result.scheduler
        sched.fetch("lm_mean", "lm_cov", "lm_anchor", "lm_id", "log_weight")
        lm_mean, lm_cov, _ = result.state.best_points(cfg.measurement)
        s = result.summary
        title = f"{s['steps']} steps, {s['particles']} particles"
        if "ate_rmse_m" in s:
            title += f", ATE {s['ate_rmse_m']:.3f} m (dead reckoning {s['dead_reckoning_ate_rmse_m']:.3f} m)"
        plot_run(out_dir / "trajectory.png", result.estimate, truth, result.dead_reckoning, lm_mean, lm_cov,
                 result.true_landmarks, title)
