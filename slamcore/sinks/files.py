"""The run's files in `--out`: config.yaml at the start, trajectory.tum step by step (an interrupted or failed run
keeps what it estimated), and at the end groundtruth.tum, dead_reckoning.tum, best_path.tum and summary.json; for a
source whose ground truth has times of its own (GPS), groundtruth.tum holds the fixes the run scored, and
trajectory_at_reference.tum the estimate at the point they measure, at their times
(README, "Checking a figure with evo")."""

from __future__ import annotations

import json

import numpy as np

from slamcore.metrics import POSITION_ONLY, pose_to_tum_row, write_tum
from slamcore.results import RunInfo, RunResult, StepRecord
from slamcore.sinks.base import Sink


class FilesSink(Sink):
    name = "files"
    finish_order = 2  # last: summary.json records the failure of a sink that finished before it

    def on_start(self, info: RunInfo) -> None:
        (self.out / "config.yaml").write_text(info.config_yaml)
        self.tum = open(self.out / "trajectory.tum", "w")  # noqa: SIM115 (closed in on_finish)

    def reads_particles(self, step: int) -> bool:
        return False

    def on_step(self, record: StepRecord) -> None:
        self.tum.write(pose_to_tum_row(record.inputs.t, record.pose) + "\n")

    def on_finish(self, result: RunResult) -> None:
        self.tum.close()
        if result.truth is not None:
            write_tum(self.out / "groundtruth.tum", result.times, result.truth)
        elif result.at_reference is not None:
            ref = result.at_reference
            x, y = ref.point
            how = [f"# slamcore: the estimate moved to the point x={x:g} m, y={y:g} m of the vehicle frame that the "
                   "ground truth measures, interpolated at its times",
                   "# slamcore: score with: evo_ape tum groundtruth.tum trajectory_at_reference.tum -a, or: slamcore "
                   f"eval trajectory.tum groundtruth.tum --point {x:g},{y:g} --interpolate --align"]
            write_tum(self.out / "groundtruth.tum", ref.t, np.column_stack([ref.truth, np.zeros(len(ref.t))]),
                      [f"{POSITION_ONLY}: the orientation is not measured and is written as the identity", *how[1:]])
            write_tum(self.out / "trajectory_at_reference.tum", ref.t, ref.estimate, how)
        write_tum(self.out / "dead_reckoning.tum", result.times, result.dead_reckoning)
        if result.best_path is not None:
            write_tum(self.out / "best_path.tum", result.times, result.best_path)
        (self.out / "summary.json").write_text(json.dumps(result.summary.dump(), indent=2, allow_nan=False) + "\n")
