"""The run's files in `--out`: config.yaml at the start, trajectory.tum step by step (an interrupted or failed run
keeps what it estimated), and at the end groundtruth.tum, dead_reckoning.tum, best_path.tum and summary.json."""

from __future__ import annotations

import json

from slamcore.metrics import pose_to_tum_row, write_tum
from slamcore.sinks import RunInfo, RunResult, Sink, StepRecord


class FilesSink(Sink):
    name = "files"

    def on_start(self, info: RunInfo) -> None:
        (self.out / "config.yaml").write_text(info.config_yaml)
        self.tum = open(self.out / "trajectory.tum", "w")  # noqa: SIM115 (closed in on_finish)

    def on_step(self, record: StepRecord) -> None:
        self.tum.write(pose_to_tum_row(record.inputs.t, record.pose) + "\n")

    def on_finish(self, result: RunResult) -> None:
        self.tum.close()
        if result.truth is not None:
            write_tum(self.out / "groundtruth.tum", result.times, result.truth)
        elif result.reference is not None:
            write_tum(self.out / "groundtruth.tum", *result.reference)
        write_tum(self.out / "dead_reckoning.tum", result.times, result.dead_reckoning)
        if result.best_path is not None:
            write_tum(self.out / "best_path.tum", result.times, result.best_path)
        (self.out / "summary.json").write_text(json.dumps(result.summary.dump(), indent=2) + "\n")
