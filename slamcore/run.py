"""One run: the loop of docs/architecture.md's "The flow of a step" (predict, observe, update, estimate, sinks)."""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

import numpy as np

from slamcore import __version__
from slamcore.blocks import PIPELINE
from slamcore.config import RunConfig, dump_config
from slamcore.errors import RunError, SlamcoreError, describe_os_error
from slamcore.evaluate import Evaluator
from slamcore.plugins import Registry
from slamcore.pose_estimate import estimate
from slamcore.record.writer import source_metadata
from slamcore.scheduler import Scheduler
from slamcore.sensor import best_particle_prediction
from slamcore.session import Session, observed
from slamcore.sinks import ParticleView, RunInfo, RunResult, Sink, StepRecord, StepTiming
from slamcore.state import FREE, PERSISTENT


def step_timing(scheduler: Scheduler) -> StepTiming:
    """The last step's per-block figures."""
    stats = {b: s for b, s in scheduler.stats.items() if s.compute_s}
    return StepTiming({b: s.compute_s[-1] for b, s in stats.items()},
                      {b: s.transfer_s[-1] for b, s in stats.items()},
                      {b: s.transfer_bytes[-1] for b, s in stats.items()})


class StopRequests:
    """While a run steps: Ctrl-C and SIGTERM ask it to stop after the step it is in, instead of raising inside
    whatever is running (a half-written log chunk); later signals during the shutdown are ignored, so the outputs
    are always written. Only the main thread can take signals; elsewhere this does nothing."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.requested = False
        self.finishing = False
        self._old: dict = {}

    def _handle(self, signum, frame) -> None:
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
    if sinks:  # a run without sinks (bench) needs no resolved config nor the source's metadata
        info = RunInfo(session.config, dump_config(session.config), session.spec,
                       source_metadata(session.config, session.source), sensor, __version__,
                       session.expected_steps())
        for sink in sinks:
            guarded(sink, sink.on_start, info)
    particles = ParticleView(scheduler)
    with StopRequests() as stops:
        return _steps(session, sinks, evaluator, particles, stops)


def _steps(session: Session, sinks: list[Sink], evaluator: Evaluator, particles: ParticleView,
           stops: StopRequests) -> RunResult:
    scheduler = session.scheduler
    interrupted, error, io_error, kind = False, None, None, RunError
    t0 = time.perf_counter()
    try:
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
            check_health(k, inputs, answer, scheduler)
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
    stops.finishing = True  # from here signals only set the flag: the outputs are written whole
    interrupted = interrupted or stops.requested
    result = evaluator.result(time.perf_counter() - t0, interrupted, error)
    failed = finish(sinks, result)
    if io_error is not None:
        raise io_error
    if error:
        raise kind(error + _where(session, result))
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


def guarded(sink: Sink, call, *args) -> None:
    """A sink's call; its failure is the run's, as one line naming the sink (a file it cannot write stays an
    OSError, which the command reports with the file's name)."""
    try:
        call(*args)
    except OSError as exc:
        if not exc.filename:  # a write deep inside a library: name the sink
            exc.filename = f"the {sink.name} sink's output"
        raise
    except (RunError, KeyboardInterrupt):
        raise
    except Exception as exc:
        raise RunError(f"sink '{sink.name}' failed: {type(exc).__name__}: {exc}") from exc


def finish(sinks: list[Sink], result: RunResult) -> Exception | None:
    """Every sink's `on_finish`, each one even when another fails (nothing logged is lost); the first failure."""
    failed = None
    for sink in sinks:
        try:
            guarded(sink, sink.on_finish, result)
        except (RunError, OSError) as exc:  # reported after the others finished
            failed = failed or exc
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
