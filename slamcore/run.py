"""One run: the loop of docs/architecture.md's "The flow of a step" (predict, observe, update, estimate, sinks)."""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

from slamcore.boundary import PluginError, contained, describe, shutting_down, unexpected
from slamcore.config import RunConfig, dump_config
from slamcore.errors import RunError, SlamcoreError, describe_os_error
from slamcore.evaluate import Evaluator
from slamcore.plugins import Registry
from slamcore.results import NotKept, NotKeptError, RunInfo, RunResult
from slamcore.scheduler import Scheduler
from slamcore.session import Session
from slamcore.signals import STOP_SIGNALS, on_stop_signal
from slamcore.sinks.base import Sink
from slamcore.sources.base import no_metadata
from slamcore.version import __version__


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


#: the fields a run keeps of every particle once its backends are closed, besides the best particle's map
#: (`Scheduler.keep_final`): what its outputs hold
FINAL: tuple[str, ...] = ("pose", "log_weight")


def run_session(session: Session, sinks: list[Sink], keep: tuple[str, ...] = FINAL) -> RunResult:
    """Run the session's steps through its scheduler, handing every step to the sinks. A runtime failure or an
    interrupt ends the loop; the sinks still finish with the steps done, then the failure is raised again. The
    result's particles keep the fields `keep` of every particle and the best particle's map (`close_backends`;
    `keep=slamcore.PERSISTENT` keeps the whole final particle set)."""
    sensor = session.sensor
    evaluator = Evaluator(session)
    started: list[Sink] = []
    if sinks:  # a run without sinks (bench) needs no resolved config nor the source's metadata
        try:  # each hook contained and checked (slamcore.boundary.source_call)
            meta = session.source.metadata()
        except PluginError as exc:  # the sinks start without the source's metadata and finish with no steps
            session.start_failure = session.start_failure or exc
            meta = no_metadata(session.config.source.kind, session.initial_pose)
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
    with StopRequests() as stops:
        return _steps(session, started, evaluator, stops, not_started, keep)


def _steps(session: Session, sinks: list[Sink], evaluator: Evaluator, stops: StopRequests,
           not_started: Exception | None = None, keep: tuple[str, ...] = FINAL) -> RunResult:
    scheduler = session.scheduler
    interrupted, error, io_error, kind, cause = False, None, None, RunError, None
    t0 = time.perf_counter()
    try:
        if not_started is not None:  # a sink that could not start: the others finish with no steps
            raise not_started
        def reads(k: int) -> bool:  # a chunk of steps (backends.chunk) ends where one reads the particle set
            return evaluator.reads_particles(k) or any(guarded_reads(sink, k) for sink in sinks)

        for record in session.records(reads, lambda: stops.requested):
            evaluator.on_step(record)
            for sink in sinks:
                guarded(sink, sink.on_step, record)
            if stops.requested and not isinstance(record.particles, NotKept):  # a chunk's steps all count
                interrupted = True
                break
    except KeyboardInterrupt:
        interrupted = True
    except SlamcoreError as exc:  # bad data found mid-run (exit 1) or a damaged log (exit 2): the sinks finish
        error, kind = str(exc), type(exc)
    except OSError as exc:  # an output that cannot be written: the other sinks still finish
        io_error, error = exc, describe_os_error(exc)
    except BaseException as exc:  # not slamcore's own nor a plugin's (those are contained): one line all the same
        error, cause = unexpected(exc), exc
    stops.finishing = True  # from here signals only set the flag: the outputs are written whole
    scheduler.leave_chunk()
    interrupted = interrupted or stops.requested
    with shutting_down():  # a plugin's KeyboardInterrupt from here on is its failure (`boundary.shutting_down`)
        result = evaluator.result(time.perf_counter() - t0, interrupted, error)
        closed = close_backends(scheduler, keep)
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


def guarded(sink: Sink, call, *args) -> None:
    """A sink's call, contained (`slamcore.boundary.contained`): its failure is the run's, as one line naming the
    sink, its plugin and the hook (a file it cannot write stays an OSError, which the command reports with the
    file's name)."""
    who, hook = describe(sink, "sink"), getattr(call, "__name__", "a call")
    with contained(who, hook):
        try:
            call(*args)
        except NotKeptError as exc:  # the sink's reads_particles said it would not read there
            raise RunError(f"{who} failed in {hook}: {exc}") from None
        except OSError as exc:
            if not exc.filename:  # a write deep inside a library: name the sink
                exc.filename = f"the {sink.name} sink's output"
            raise


def guarded_reads(sink: Sink, k: int) -> bool:
    """A sink's `reads_particles(k)`, contained as its other calls are."""
    with contained(describe(sink, "sink"), "reads_particles"):
        return bool(sink.reads_particles(k))


def close_backends(scheduler: Scheduler, keep: tuple[str, ...] = FINAL) -> SlamcoreError | None:
    """After the last step and before the sinks finish: the fields `keep` of every particle and the best
    particle's map fetched to the host, where they stay readable (`Scheduler.keep_final`), then every backend
    closed (`Scheduler.close`, each a contained call). A failure here (a backend's `close` that raises or exits, a
    last download) is returned, so the run's summary carries it as it carries a failure in a step: closing the
    backends before the sinks finish is what lets summary.json and run.mcap name it. `Session.close` then finds
    them closed."""
    try:
        scheduler.keep_final(keep)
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
    n = result.summary.steps
    return f" ({'the step before it is' if n == 1 else f'the {n} steps before it are'} in {out})" if out else ""


def run(cfg: RunConfig, out: str | Path | None = None, progress: bool | None = None,
        registry: Registry | None = None, owned: bool = False, keep: tuple[str, ...] = FINAL) -> RunResult:
    """Run FastSLAM 2.0 as configured. With `out`, the run's sinks write their files there (also after a
    failure), through `slamcore.outdir.OutputFolder` (`owned` as there). The result's particles hold the fields
    `keep` of every particle and the best particle's map (`run_session`)."""
    session = Session(cfg, registry)
    try:
        return run_session(session, session.sinks(out, progress, owned), keep)
    finally:
        session.close()


__all__ = ["FINAL", "run", "run_session"]
