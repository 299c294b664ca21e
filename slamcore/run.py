"""One run: the loop of docs/architecture.md's "The flow of a step" (predict, observe, update, estimate, sinks)."""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

import numpy as np

from slamcore import __version__
from slamcore.blocks import PIPELINE
from slamcore.boundary import PluginError, contained, describe, shutting_down, unexpected
from slamcore.config import RunConfig, dump_config
from slamcore.errors import RunError, SlamcoreError, describe_os_error
from slamcore.evaluate import Evaluator
from slamcore.plugins import Registry
from slamcore.pose_estimate import estimate
from slamcore.record.writer import source_metadata
from slamcore.scheduler import Scheduler
from slamcore.sensor import best_particle_prediction
from slamcore.session import Session, observed
from slamcore.signals import STOP_SIGNALS, on_stop_signal
from slamcore.sinks import ParticleView, RunInfo, RunResult, Sink, StepRecord, StepTiming
from slamcore.state import FREE, PERSISTENT


def step_timing(scheduler: Scheduler) -> StepTiming:
    """The last step's per-block figures."""
    stats = {b: s for b, s in scheduler.stats.items() if s.compute_s}
    return StepTiming({b: s.compute_s[-1] for b, s in stats.items()},
                      {b: s.transfer_s[-1] for b, s in stats.items()},
                      {b: s.transfer_bytes[-1] for b, s in stats.items()})


class StopRequests:
    """While a run steps: Ctrl-C, SIGTERM and SIGHUP (`slamcore.signals.STOP_SIGNALS`; a closed terminal leaves
    it first) ask it to stop after the step it is in, instead of raising inside whatever is running (a
    half-written log chunk); later signals during the shutdown are ignored, so the outputs are always written.
    Only the main thread can take signals; elsewhere this does nothing."""

    SIGNALS = STOP_SIGNALS

    def __init__(self) -> None:
        self.requested = False
        self.finishing = False
        self._old: dict = {}

    def _handle(self, signum, frame) -> None:
        on_stop_signal(signum)
        if self.requested and not self.finishing:  # a second one while a step is stuck: break out of it
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> StopRequests:
        if threading.current_thread() is threading.main_thread():
            self._old = {s: signal.signal(s, self._handle) for s in self.SIGNALS}
        return self

    def __exit__(self, *exc) -> None:
        for s, old in self._old.items():
            signal.signal(s, old)


def run_session(session: Session, sinks: list[Sink]) -> RunResult:
    """Run the session's steps through its scheduler, handing every step to the sinks. A runtime failure or an
    interrupt ends the loop; the sinks still finish with the steps done, then the failure is raised again."""
    scheduler, sensor = session.scheduler, session.sensor
    evaluator = Evaluator(session)
    started: list[Sink] = []
    if sinks:  # a run without sinks (bench) needs no resolved config nor the source's metadata
        try:  # each hook contained and checked (slamcore.boundary.source_call)
            meta = source_metadata(session.config, session.source)
        except PluginError as exc:  # the sinks start without the source's metadata and finish with no steps
            session.start_failure = session.start_failure or exc
            meta = source_metadata(session.config, None, session.initial_pose)
        info = RunInfo(session.config, dump_config(session.config), session.spec, meta, sensor, __version__,
                       session.expected_steps())
    # a source hook or a backend's bind that failed before the first step, or a sink that could not be made: the
    # sinks finish with no steps
    not_started: Exception | None = getattr(session, "start_failure", None) or getattr(session, "sink_failure", None)
    if sinks:
        for sink in sinks:  # every one is started; one that fails stops the run before its first step
            try:
                guarded(sink, sink.on_start, info)
                started.append(sink)
            except (SlamcoreError, OSError) as exc:
                not_started = not_started or exc
    particles = ParticleView(scheduler)
    with StopRequests() as stops:
        return _steps(session, started, evaluator, particles, stops, not_started)


def _steps(session: Session, sinks: list[Sink], evaluator: Evaluator, particles: ParticleView,
           stops: StopRequests, not_started: Exception | None = None) -> RunResult:
    scheduler = session.scheduler
    interrupted, error, io_error, kind, cause = False, None, None, RunError, None
    health = Health(session)
    t0 = time.perf_counter()
    try:
        if not_started is not None:  # a sink that could not start: the others finish with no steps
            raise not_started
        for k, step in session.steps():
            if stops.requested:
                interrupted = True
                break
            inputs = session.inputs(k, step)
            scheduler.predict(inputs)
            seen = session.observe(step, lambda: best_particle_prediction(scheduler))
            inputs = observed(inputs, seen)
            outputs = scheduler.update(inputs)
            answer = estimate(scheduler, session.config.filter)
            health.check(k, inputs, answer)
            record = StepRecord(step, inputs, seen, outputs, answer.pose, step_timing(scheduler), particles,
                                answer.cov)
            evaluator.on_step(record)
            for sink in sinks:
                guarded(sink, sink.on_step, record)
    except KeyboardInterrupt:
        interrupted = True
    except SlamcoreError as exc:  # bad data found mid-run (exit 1) or a damaged log (exit 2): the sinks finish
        error, kind = str(exc), type(exc)
    except OSError as exc:  # an output that cannot be written: the other sinks still finish
        io_error, error = exc, describe_os_error(exc)
    except BaseException as exc:  # not slamcore's own nor a plugin's (those are contained): one line all the same
        error, cause = unexpected(exc), exc
    stops.finishing = True  # from here signals only set the flag: the outputs are written whole
    interrupted = interrupted or stops.requested
    with shutting_down():  # a plugin's KeyboardInterrupt from here on is its failure (`boundary.shutting_down`)
        result = evaluator.result(time.perf_counter() - t0, interrupted, error)
        closed = close_backends(scheduler)
        if closed is not None and error is None:  # the run's first failure is the one it reports
            error, kind = str(closed), type(closed)
            result.summary.error = error
        failed = finish(sinks, result)
    if io_error is not None:
        raise io_error
    if error:
        raise kind(error + _where(session, result)) from cause
    if evaluator.failure is not None:  # an end-of-run source hook: the summary holds it, the sinks finished
        raise PluginError(str(evaluator.failure) + _where(session, result))
    if failed:
        raise failed
    return result


def _writers(field: str) -> str:
    """The blocks that compute a field (FB5 only copies what the others wrote)."""
    return "/".join(b.name for b in PIPELINE if field in b.writes and b.name != "FB5")


def check_health(k: int, inputs, answer, scheduler: Scheduler) -> None:
    """A step whose estimate or its covariance is not finite stops the run here, before any sink sees it, with one
    line naming the step, the fields that went non-finite with the blocks that write them, and what the step was
    given (finite input can still overflow the models: a range of 1e308)."""
    cov = answer.cov
    if np.all(np.isfinite(answer.pose)) and (cov is None or np.all(np.isfinite(cov))):
        return
    fields = scheduler.fetch("pose", "pose_cov", "log_weight", "lm_mean", "lm_cov", "lm_id")
    used = fields["lm_id"] != FREE
    bad = [name for name in ("pose", "pose_cov", "log_weight") if not np.all(np.isfinite(fields[name]))]
    bad += [name for name in ("lm_mean", "lm_cov") if not np.all(np.isfinite(fields[name][used]))]
    named = ", ".join(f"{name} (written by {_writers(name)})" for name in bad) \
        or "none of the particle set's fields (the estimate's own arithmetic)"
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
    bad = ~np.all(np.isfinite(cov), axis=(-2, -1))
    good = ~bad
    if np.any(good):
        c = cov[good]
        scale = np.max(np.abs(c), axis=(-2, -1))
        asym = np.max(np.abs(c - np.swapaxes(c, -1, -2)), axis=(-2, -1)) > SYMMETRY_TOLERANCE * scale
        if c.shape[-1] == 2:  # the 2-D landmarks' closed form, eigvalsh's cost at every step spared
            half, dif = 0.5 * (c[:, 0, 0] + c[:, 1, 1]), 0.5 * (c[:, 0, 0] - c[:, 1, 1])
            r = np.hypot(dif, 0.5 * (c[:, 0, 1] + c[:, 1, 0]))
            eig = np.stack([half - r, half + r], axis=-1)
        else:
            eig = np.linalg.eigvalsh(0.5 * (c + np.swapaxes(c, -1, -2)))
        top = np.max(np.abs(eig), axis=-1)
        low = eig[..., 0] <= LM_COV_MIN_RATIO * top if strict else eig[..., 0] < -PSD_TOLERANCE * top
        if strict:
            low |= top <= 0
        bad[good] = asym | low
    return bad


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
    """

    def __init__(self, session: Session):
        self.scheduler = session.scheduler
        self.motion = session.spec.motion
        self.last = np.asarray(session.state["pose"], float).mean(axis=0)  # every particle starts there
        self.spread = 0.0

    def travel(self, controls: np.ndarray) -> tuple[float, float]:
        """The path length of a step's readings and its std under the motion model's noise."""
        u = np.asarray(controls, float).reshape(-1, 3)
        if not len(u):
            return 0.0, 0.0
        ds, _ = self.motion.displacement(u)
        J = self.motion.displacement_jacobian(u)[..., 0, :]  # d(delta_s)/d(u1, u2)
        var = np.sum((J * self.motion.control_std(u)) ** 2)
        return float(np.sum(np.abs(ds))), float(np.sqrt(var))

    def check(self, k: int, inputs, answer) -> None:
        """Stop the run (RunError, one line) when step k's estimate is not finite or not plausible."""
        scheduler = self.scheduler
        check_health(k, inputs, answer, scheduler)
        where = f"step {k} (t={inputs.t:.3f})"
        f = scheduler.fetch("pose", "log_weight")
        if np.any(np.isnan(f["log_weight"])):
            raise RunError(f"{where}: NaN log-weights (written by {_writers('log_weight')}) after this step's "
                           f"update, from {inputs.K} observations; check the measurement model's noise "
                           "(measurement.sigma_*) and the input")
        m = int(np.argmax(f["log_weight"]))
        p = scheduler.fetch_particle(m, "pose_cov", "lm_cov", "lm_mean", "lm_id")
        covs = [p["pose_cov"]] if answer.cov is None else [p["pose_cov"], answer.cov]
        bad_pose = _not_spd(np.stack(covs), strict=False)  # one call for both
        if len(bad_pose) > 1 and bad_pose[1]:
            raise RunError(f"{where}: the estimate's covariance is not symmetric positive semi-definite; check the "
                           "motion and measurement noise")
        if bad_pose[0]:
            raise RunError(f"{where}: particle {m}'s pose covariance (pose_cov, written by {_writers('pose_cov')}) "
                           "is not symmetric positive semi-definite; check motion.noise_abs and motion.noise_rel")
        used = p["lm_id"] != FREE
        bad = _not_spd(p["lm_cov"][used], strict=True) | ~np.all(np.isfinite(p["lm_mean"][used]), axis=-1)
        if bad.any():
            ids = p["lm_id"][used][bad]
            raise RunError(f"{where}: {int(bad.sum())} landmark covariances of the highest-weight particle {m} "
                           f"(lm_cov, written by {_writers('lm_cov')}; landmark ids {', '.join(map(str, ids[:5]))}"
                           f"{', ...' if len(ids) > 5 else ''}) are not positive definite or not finite; the "
                           "measurement noise (measurement.sigma_*) may be too small for the data, or an "
                           f"observation absurd (the step's largest value is "
                           f"{np.max(np.abs(inputs.z)) if inputs.K else 0:.3g})")
        travel, sigma = self.travel(inputs.controls)
        allowed = self.spread + travel + JUMP_SIGMAS * sigma + JUMP_MARGIN_M
        moved = float(np.hypot(*(np.asarray(answer.pose[:2], float) - self.last[:2])))
        if moved > allowed:
            raise RunError(f"{where}: the estimate moved {moved:.3g} m in one step, but the odometry allows "
                           f"{allowed:.3g} m ({travel:.3g} m travelled, its noise {sigma:.3g} m std x "
                           f"{JUMP_SIGMAS:g}, the particles' spread {self.spread:.3g} m, {JUMP_MARGIN_M:g} m margin); "
                           "the filter diverged: check the measurement noise (measurement.sigma_*) against the data")
        self.last = np.asarray(answer.pose, float)
        self.spread = float(np.max(np.hypot(*(f["pose"][:, :2] - self.last[:2]).T), initial=0.0))


def guarded(sink: Sink, call, *args) -> None:
    """A sink's call, contained (`slamcore.boundary.contained`): its failure is the run's, as one line naming the
    sink, its plugin and the hook (a file it cannot write stays an OSError, which the command reports with the
    file's name)."""
    with contained(describe(sink, "sink"), getattr(call, "__name__", "a call")):
        try:
            call(*args)
        except OSError as exc:
            if not exc.filename:  # a write deep inside a library: name the sink
                exc.filename = f"the {sink.name} sink's output"
            raise


def close_backends(scheduler: Scheduler) -> SlamcoreError | None:
    """After the last step and before the sinks finish: the final particle set fetched to the host (it stays
    readable there), then every backend closed (`Scheduler.close`, each a contained call). A failure here (a
    backend's `close` that raises or exits, a last download) is returned, so the run's summary carries it as it
    carries a failure in a step: closing the backends before the sinks finish is what lets summary.json and
    run.mcap name it. `Session.close` then finds them closed."""
    try:
        scheduler.fetch(*PERSISTENT)
        scheduler.close()
    except SlamcoreError as exc:
        return exc
    except OSError as exc:  # a last download's file (a device's): the line names it
        return RunError(describe_os_error(exc))
    return None


def finish(sinks: list[Sink], result: RunResult) -> Exception | None:
    """Every sink's `on_finish`, each one even when another fails (nothing logged is lost); the first failure.

    The summary carries the error the run ends with. Sinks finish in ascending `Sink.finish_order` (those that
    record no summary, then run.mcap, then summary.json last), and a failing `on_finish` writes its one line into
    `result.summary.error` (when the run has no error of its own) before the next sink finishes, so the summary
    that run.mcap and summary.json record names the failure the command reports."""
    failed = None
    for sink in sorted(sinks, key=lambda s: s.finish_order):
        try:
            guarded(sink, sink.on_finish, result)
        except (SlamcoreError, OSError) as exc:  # reported after the others finished
            failed = failed or exc
            if result.summary.error is None:
                result.summary.error = describe_os_error(exc) if isinstance(exc, OSError) else str(exc)
    return failed


def _where(session: Session, result: RunResult) -> str:
    out = session.output.final if session.output is not None else None
    return f" (the {result.summary.steps} steps before it are in {out})" if out else ""


def run(cfg: RunConfig, out: str | Path | None = None, progress: bool | None = None,
        registry: Registry | None = None, owned: bool = False) -> RunResult:
    """Run FastSLAM 2.0 as configured. With `out`, the run's sinks write their files there (also after a
    failure), through `slamcore.outdir.OutputFolder` (`owned` as there)."""
    session = Session(cfg, registry)
    try:
        result = run_session(session, session.sinks(out, progress, owned))
        session.scheduler.fetch(*PERSISTENT)  # the final particle set stays readable once the backends are closed
        return result
    finally:
        session.close()


__all__ = ["run", "run_session"]
