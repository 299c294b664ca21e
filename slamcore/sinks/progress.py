"""Progress (`output.sinks.progress`): a bar with the total and the time left on a terminal, shown once a run has
taken a second; a plain line every PLAIN_EVERY_S seconds when stderr is not a terminal (a log file, CI), unless
`output.sinks.progress: false`."""

from __future__ import annotations

import sys
import time

from pydantic import Field

from slamcore.results import RunInfo, RunResult, StepRecord
from slamcore.sinks.base import Sink, SinkOptions

PLAIN_EVERY_S = 10.0


def progress_line(done: int, total: int | None, elapsed: float) -> str:
    """`FastSLAM 2.0: step 880 of 6000 (15%), 12 s, about 1 min 8 s left` (without a total: steps and time)."""
    if not total:
        return f"FastSLAM 2.0: step {done}, {duration(elapsed)}"
    left = elapsed * (total - done) / max(done, 1)
    return f"FastSLAM 2.0: step {done} of {total} ({100 * done / total:.0f}%), {duration(elapsed)}, about " \
           f"{duration(left)} left"


def duration(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s} s" if s < 60 else f"{s // 60} min {s % 60} s"


class ProgressOptions(SinkOptions):
    """`output.sinks.progress`: whether and how a run shows its progress."""

    enabled: bool | None = Field(None, description="default (null): a bar on a terminal and a plain line every "
                                 "10 s elsewhere (a log, CI); true the bar always; false nothing")


class ProgressSink(Sink):
    name = "progress"
    Options = ProgressOptions
    writes_files = False  # it draws on the terminal

    @classmethod
    def wants(cls, config, out) -> bool:
        return cls.options_in(config).enabled is not False

    def on_start(self, info: RunInfo) -> None:
        self.t0 = self.last = time.perf_counter()
        self.bar = self.task = None
        self.total = info.expected_steps
        self.terminal = self.options.enabled or sys.stderr.isatty()

    def reads_particles(self, step: int) -> bool:
        return False

    def on_step(self, record: StepRecord) -> None:
        now = time.perf_counter()
        done = record.inputs.step + 1
        if not self.terminal:
            if now - self.last >= PLAIN_EVERY_S:
                self.last = now
                print(progress_line(done, self.total, now - self.t0), file=sys.stderr, flush=True)
            return
        if self.bar is None:
            if now - self.t0 < 1.0:
                return
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("FastSLAM 2.0"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                                transient=True)
            self.bar.start()
            self.task = self.bar.add_task("run", total=self.total)
        self.bar.update(self.task, completed=done)

    def on_finish(self, result: RunResult) -> None:
        if self.bar is not None:
            self.bar.stop()
