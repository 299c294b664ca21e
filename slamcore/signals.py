"""Signals and terminals (issue 27, rule 5): which signals end a command, and what each process does with them.

One rule, in this one place:

- `STOP_SIGNALS` (Ctrl-C's SIGINT, SIGTERM, and SIGHUP: the terminal or ssh session was closed, unless slamcore
  was started with SIGHUP ignored, as `nohup` does: then it stays ignored) end a command
  the same way: a run stops after the step it is in and writes its outputs whole (`slamcore.run.StopRequests`),
  any other command stops where it is, and the command prints one line and exits 130. A SIGHUP first points the
  standard streams that were the closed terminal at /dev/null (`detach_terminal`), since writing to a hung-up
  terminal fails (EIO) and would turn the orderly end into a lost run.
- Worker processes (cpu_mp's, a local sweep's) ignore all of them (`ignore_stop_signals`): the parent decides,
  so Ctrl-C, which the terminal sends to every process of the group, gives one line, not a traceback from each.
- Ctrl-C while the `slamcore` command is still importing (`import slamcore`, before `slamcore.cli.main` takes
  the signals over; `guard_imports`) prints the same one line and exits 130 at once: nothing was written yet.
- A stop signal during a plugin's `availability()` (which imports pyopencl's or moderngl's native modules: an
  extension's initialisation cannot take an exception half way, and nanobind prints a traceback of its own) is
  held until the call returns, then handled as any other (`stop_signals_held`).
- A stop signal noted (`RECEIVED`) keeps exit 130 when the output pipe then breaks (`| tee` closed with the
  terminal), where a plain broken pipe (`| head`) is exit 0.
- Time while the process is stopped (Ctrl-Z, SIGSTOP) counts towards no stall limit (`RunningClock`).
- Every pool of worker processes (cpu_mp's, a local sweep's) is started from `worker_context`, and every shared
  memory block made after `start_resource_tracker`, which starts multiprocessing's resource tracker with SIGHUP
  ignored: a SIGHUP to the whole process group then reaches no process that dies of it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import stat
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

_HUP = getattr(signal, "SIGHUP", None)
#: SIGHUP ignored when slamcore started (`nohup slamcore run ...`, whose point is to outlive the terminal; the
#: ignore is inherited by every process it starts): then slamcore leaves it ignored, and it is no stop signal.
HUP_IGNORED = _HUP is not None and signal.getsignal(_HUP) is signal.SIG_IGN
STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP"))
    if s is not None and not (s == _HUP and HUP_IGNORED))


def detach_terminal() -> None:
    """Point stdin, stdout and stderr at /dev/null where they are a terminal (after SIGHUP it is gone), so that
    the rest of the command (the outputs, its last line) never fails writing to it. Safe in a signal handler."""
    try:
        null = os.open(os.devnull, os.O_RDWR)
    except OSError:
        return
    try:
        for fd in (0, 1, 2):
            try:
                if _terminal(fd, null):
                    os.dup2(null, fd)
            except OSError:
                pass
    finally:
        os.close(null)


def _terminal(fd: int, null: int) -> bool:
    """Whether `fd` is a terminal, a hung-up one included (isatty fails on it: any character device but
    /dev/null)."""
    if os.isatty(fd):
        return True
    st = os.fstat(fd)
    return stat.S_ISCHR(st.st_mode) and st.st_rdev != os.fstat(null).st_rdev


RECEIVED: list[int] = []  # the stop signals this command has taken (`slamcore.cli.main` clears it)


def on_stop_signal(signum: int) -> None:
    """What every handler of a stop signal does first: note it (RECEIVED: a command whose output pipe then breaks,
    its reader gone with the terminal, still exits 130), and after SIGHUP leave the terminal
    (`detach_terminal`)."""
    RECEIVED.append(signum)
    if _HUP is not None and signum == _HUP:
        detach_terminal()  # (what Python's buffers hold goes to /dev/null at their next flush)


def ignore_stop_signals() -> None:
    """In a worker process: ignore every stop signal (the parent process decides)."""
    for s in STOP_SIGNALS:
        signal.signal(s, signal.SIG_IGN)


def start_resource_tracker() -> None:
    """Start multiprocessing's resource tracker, if it is not running, with SIGHUP ignored and blocked: before
    the first semaphore or shared memory block that would start it (`worker_context`, cpu_mp's shared arrays).

    The tracker is a process of its own, which unlinks what a dead process left; it ignores SIGINT and SIGTERM,
    but not SIGHUP. A SIGHUP to the process group (a closed terminal, `timeout` passing a signal on to its
    group) killed it, and a sweep's or a cpu_mp run's one line came with multiprocessing's "resource_tracker:
    process died unexpectedly" warning and a KeyError traceback for each of its semaphores and blocks. An
    ignored disposition and a blocked mask both survive fork and exec, so the tracker starts with both. In this
    process SIGHUP is blocked while the tracker starts, so one that comes then waits and is handled after, not
    lost (Linux keeps a blocked signal pending though its handler is SIG_IGN for the moment), and its handler is
    put back. Without SIGHUP (not POSIX), or outside the main thread, what can be done is done."""
    import threading
    from multiprocessing import resource_tracker

    if _HUP is None or not hasattr(signal, "pthread_sigmask"):
        resource_tracker.ensure_running()
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {_HUP})
    try:
        old = signal.getsignal(_HUP)
        ignore = (old is not None and threading.current_thread() is threading.main_thread()
                  and _HUP not in signal.sigpending())  # (SIG_IGN would discard a SIGHUP already waiting)
        if ignore:
            signal.signal(_HUP, signal.SIG_IGN)
        try:
            resource_tracker.ensure_running()
        finally:
            if ignore:
                signal.signal(_HUP, old)
    finally:
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {_HUP})


def worker_context() -> Any:
    """The multiprocessing context every pool of slamcore starts its workers from (cpu_mp's, a local sweep's):
    spawn (a fresh interpreter: no GPU context or thread state inherited by fork), the resource tracker that its
    queues and locks need started first (`start_resource_tracker`)."""
    import multiprocessing

    start_resource_tracker()
    return multiprocessing.get_context("spawn")


def is_command() -> bool:
    """Whether this process is the `slamcore` command (its console script, or `python -m slamcore.cli`), not a
    program that imports slamcore as a library."""
    argv = list(getattr(sys, "orig_argv", sys.argv))
    if os.path.basename(sys.argv[0] if sys.argv else "") == "slamcore":  # the console script
        return True
    if "-m" in argv[:-1]:  # (sys.argv[0] is "-m" while `python -m` imports the module's package)
        return argv[argv.index("-m") + 1] in ("slamcore", "slamcore.cli")
    return False


@contextlib.contextmanager
def stop_signals_held() -> Iterator[None]:
    """Stop signals that come during the block are noted and handed to their handlers when it ends, in the order
    they came (the first handler raises KeyboardInterrupt, or exits, as it would have). Outside the main thread,
    where Python runs no handler, the block runs as it is."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    came: list[int] = []
    old = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    for s in STOP_SIGNALS:
        signal.signal(s, lambda signum, frame: came.append(signum))
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        for signum in came:
            handler = old[signum]
            if callable(handler):
                handler(signum, None)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(signum)


def _interrupted_while_importing(signum, frame) -> None:
    os.write(2, b"slamcore: interrupted\n")
    os._exit(130)  # nothing is written yet, nothing to finish: no traceback from the middle of an import


def guard_imports() -> None:
    """In the `slamcore` command only: Ctrl-C before `main` takes the signals over is one line and exit 130."""
    if is_command() and signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _interrupted_while_importing)



class RunningClock:
    """Seconds that count towards a stall limit: only the time this process was running (issue 27, rule 5).
    CLOCK_MONOTONIC also counts the time the process group spent stopped (Ctrl-Z, SIGSTOP, a suspended machine),
    after which a healthy worker or import would look stuck. So a wait is cut into slices of at most SLICE_S,
    and a slice that took longer than SLICE_S + GAP_S on the monotonic clock counts as SLICE_S + GAP_S (the rest
    was a stop); work done in this process between waits (`lap`) counts its CPU time and GAP_S at most, and CPU
    time stops with the process. A worker stopped on its own (this process running) still stalls within the
    limit. Used by cpu_mp's wait on its workers and by the plugins' import limit."""

    SLICE_S = 0.25
    GAP_S = 1.0

    def __init__(self) -> None:
        self.elapsed = 0.0
        self._mono, self._cpu = time.monotonic(), time.process_time()

    def lap(self) -> None:
        """Count the time since the last reading (work done in this process): no more than its CPU time."""
        mono, cpu = time.monotonic(), time.process_time()
        self.elapsed += max(0.0, min(mono - self._mono, cpu - self._cpu + self.GAP_S))
        self._mono, self._cpu = mono, cpu

    def wait(self, objects: list, limit: float) -> list:
        """`multiprocessing.connection.wait` on `objects` until one is ready (returned) or `elapsed` reaches
        `limit` ([])."""
        from multiprocessing.connection import wait

        return self.until(lambda timeout: wait(objects, timeout=timeout), limit) or []

    def until(self, step: Callable[[float], Any], limit: float) -> Any:
        """Call `step(timeout)` (a wait of at most `timeout` s that returns something true once done) until it
        returns something true, which is returned, or `elapsed` reaches `limit` (None)."""
        while True:
            left = limit - self.elapsed
            if left <= 0:
                return None
            t = time.monotonic()
            done = step(min(left, self.SLICE_S))
            now = time.monotonic()
            self.elapsed += min(now - t, self.SLICE_S + self.GAP_S)
            self._mono, self._cpu = now, time.process_time()
            if done:
                return done


guard_imports()  # at `import slamcore`, which imports this module first

__all__ = ["HUP_IGNORED", "RECEIVED", "STOP_SIGNALS", "RunningClock", "detach_terminal", "guard_imports",
           "ignore_stop_signals", "is_command", "on_stop_signal", "start_resource_tracker", "stop_signals_held",
           "worker_context"]
