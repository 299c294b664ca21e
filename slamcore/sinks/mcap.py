"""run.mcap (`output.sinks.mcap`): the run's log, which Foxglove opens and `slamcore replay` re-runs."""

from __future__ import annotations

from slamcore.record.writer import LogOptions, RunRecorder
from slamcore.results import RunInfo, RunResult, StepRecord
from slamcore.sinks.base import Sink

#: /map's one cell field: map.pgm's values (occupied 0, free 254, unknown 205), grey under a colormap
CELL_FIELD = "pixel"


class McapSink(Sink):
    name = "mcap"
    Options = LogOptions
    finish_order = 1  # after the sinks that record no summary: its summary records their failure

    def on_start(self, info: RunInfo) -> None:
        self.recorder = RunRecorder(self.out / "run.mcap", info.config_yaml, self.options, info.source_meta,
                                    info.version, sensor=info.sensor,
                                    measurement=info.config.measurement)

    def on_step(self, record: StepRecord) -> None:
        self.recorder.step(record)

    def on_finish(self, result: RunResult) -> None:
        grid = result.products.get("grid")  # the grid sink's, finished before this one
        if grid is not None and len(result.times):
            self.recorder.grid(float(result.times[-1]), grid.cells(), grid.origin, grid.resolution, CELL_FIELD)
        ref = result.at_reference
        self.recorder.close(result.summary.dump(), result.particles, None if ref is None else ref.alignment)
