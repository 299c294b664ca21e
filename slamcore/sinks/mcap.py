"""run.mcap (`output.sinks.mcap`): the run's log, which Foxglove opens and `slamcore replay` re-runs.

The live view (`output.sinks.live`, `slamcore run --live`) is the same log stream served while the run runs
(`slamcore.live.LiveServer`). With run.mcap on, the mcap sink's recorder has the server as a second destination,
so each message is encoded once for both; without it, the live sink is a recorder with the server alone."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from slamcore.live import DEFAULT_HOST, DEFAULT_PORT, LiveServer, require_sdk
from slamcore.record.writer import LogOptions, RunRecorder
from slamcore.results import RunInfo, RunResult, StepRecord
from slamcore.sinks.base import Sink, SinkOptions

#: /map's one cell field: map.pgm's values (occupied 0, free 254, unknown 205), grey under a colormap
CELL_FIELD = "pixel"


class McapSink(Sink):
    name = "mcap"
    Options = LogOptions
    finish_order = 1  # after the sinks that record no summary: its summary records their failure

    def log_path(self) -> Path | None:
        return self.out / "run.mcap"

    def on_start(self, info: RunInfo) -> None:
        live = LiveSink.options_in(self.config)
        self.live = LiveServer(live.host, live.port, live.realtime, live.wait_for_viewer) if live.enabled else None
        try:  # the log's cadences are the mcap sink's options, live or not: the same channels, the same messages
            self.recorder = RunRecorder(self.log_path(), info.config_yaml, McapSink.options_in(self.config),
                                        info.source_meta, info.version, sensor=info.sensor,
                                        measurement=info.config.measurement, live=self.live)
        except BaseException:
            self.on_finish(None)
            raise

    def reads_particles(self, step: int) -> bool:
        """The log's particles, map, associations, and (under filter.estimate: mean) the covariance it computes
        from the particles, at the steps its options say (`RunRecorder.reads_particles`)."""
        return self.config.filter.estimate == "mean" or self.recorder.reads_particles(step)

    def on_step(self, record: StepRecord) -> None:
        if self.live is not None:
            self.live.pace(record.inputs.t)
        self.recorder.step(record)

    def on_finish(self, result: RunResult | None) -> None:
        try:
            if result is not None:
                grid = result.products.get("grid")  # the grid sink's, finished before this one
                if grid is not None and len(result.times):
                    self.recorder.grid(float(result.times[-1]), grid.cells(), grid.origin, grid.resolution,
                                       CELL_FIELD)
                ref = result.at_reference
                self.recorder.close(result.summary.dump(), result.particles, None if ref is None else ref.alignment)
        finally:  # also after a failure: the port is free again
            if self.live is not None:
                self.live.close()


class LiveOptions(SinkOptions):
    """`output.sinks.live`: the live view, the run's log stream (run.mcap's channels) served over the Foxglove
    WebSocket protocol while it runs (`slamcore run --live [HOST:PORT]`; needs `pip install 'slamcore[live]'`)."""

    enabled: bool = Field(False, description="serve the live view (--live)")
    host: str = Field(DEFAULT_HOST, description="address to listen on: loopback unless you name another (--live "
                      "HOST:PORT; 0.0.0.0 for every interface)")
    port: int = Field(DEFAULT_PORT, ge=0, le=65535, description="port (Foxglove's default 8765; 0 picks a free one, "
                      "printed on stderr)")
    realtime: bool = Field(False, description="pace the steps to the log's clock: step k is published no earlier "
                           "than its time minus the first step's time after the first is published (--realtime)")
    wait_for_viewer: bool = Field(False, description="before the first step is published, wait until a viewer "
                                  "subscribes (Ctrl-C stops waiting) (--wait-for-viewer)")


class LiveSink(McapSink):
    """The live view without run.mcap: a recorder whose one destination is the server."""

    name = "live"
    Options = LiveOptions
    writes_files = False

    @classmethod
    def wants(cls, config, out) -> bool:
        if not cls.options_in(config).enabled:
            return False
        require_sdk()  # one line before the run starts, not a failed run
        return not McapSink.wants(config, out)  # with run.mcap, the mcap sink serves it (one encoding)

    def log_path(self) -> Path | None:
        return None
