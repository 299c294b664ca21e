"""run.mcap (`output.mcap`): the run's log, which Foxglove opens and `slamcore replay` re-runs."""

from __future__ import annotations

from slamcore.record.writer import RunRecorder
from slamcore.sinks import RunInfo, RunResult, Sink, StepRecord


class McapSink(Sink):
    name = "mcap"
    finish_order = 1  # after the sinks that record no summary: its summary records their failure

    @classmethod
    def wants(cls, config, out) -> bool:
        return out is not None and config.output.mcap

    def on_start(self, info: RunInfo) -> None:
        self.recorder = RunRecorder(self.out / "run.mcap", info.config_yaml, info.config.output, info.source_meta,
                                    info.version, sensor=info.sensor,
                                    measurement=info.config.measurement)

    def on_step(self, record: StepRecord) -> None:
        self.recorder.step(record)

    def on_finish(self, result: RunResult) -> None:
        ref = result.at_reference
        self.recorder.close(result.summary.dump(), result.particles, None if ref is None else ref.alignment)
