"""The progress bar (`output.progress`; default: when stderr is a terminal), shown once a run has taken a second."""

from __future__ import annotations

import sys
import time

from slamcore.sinks import RunInfo, RunResult, Sink, StepRecord


class ProgressSink(Sink):
    name = "progress"

    @classmethod
    def wants(cls, config, out) -> bool:
        shown = config.output.progress
        return shown if shown is not None else sys.stderr.isatty()

    def on_start(self, info: RunInfo) -> None:
        self.t0 = time.perf_counter()
        self.bar = self.task = None
        known = [n for n in (info.config.steps, getattr(info.config.source, "steps", None)) if n]
        self.total = min(known) if known else None

    def on_step(self, record: StepRecord) -> None:
        if self.bar is None:
            if time.perf_counter() - self.t0 < 1.0:
                return
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self.bar = Progress(TextColumn("FastSLAM 2.0"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                                transient=True)
            self.bar.start()
            self.task = self.bar.add_task("run", total=self.total)
        self.bar.update(self.task, completed=record.inputs.step + 1)

    def on_finish(self, result: RunResult) -> None:
        if self.bar is not None:
            self.bar.stop()
