"""A third-party sink: the estimate and N_eff of every `every`-th step in `pose.csv` beside the run's other files.

Its options are the config's `output.sinks.pose_csv` section, validated by `PoseCsv.Options`:

    output:
      sinks:
        pose_csv: {every: 10}      # or `pose_csv: false` to leave it out
"""

from __future__ import annotations

from pydantic import Field

from slamcore import hookimpl
from slamcore.sinks import RunInfo, RunResult, Sink, SinkOptions, StepRecord


class PoseCsvOptions(SinkOptions):
    """`output.sinks.pose_csv`: which steps pose.csv holds."""

    every: int = Field(1, gt=0, description="write every N-th step (the first included)")


class PoseCsv(Sink):
    name = "pose_csv"
    Options = PoseCsvOptions

    def on_start(self, info: RunInfo) -> None:
        self.file = open(self.out / "pose.csv", "w")  # noqa: SIM115 (closed in on_finish)
        self.file.write("step,t,x,y,theta,neff\n")

    def reads_particles(self, step: int) -> bool:
        """It reads the estimate and N_eff, never the particle set (so backends.chunk may run steps in chunks)."""
        return False

    def on_step(self, record: StepRecord) -> None:
        if record.inputs.step % self.options.every:
            return
        x, y, theta = (float(v) for v in record.pose)
        neff = float(record.outputs.get("neff", float("nan")))
        self.file.write(f"{record.inputs.step},{float(record.inputs.t)!r},{x!r},{y!r},{theta!r},{neff!r}\n")

    def on_finish(self, result: RunResult) -> None:
        if result.summary.ate_rmse_m is not None:
            self.file.write(f"# ate_rmse_m {float(result.summary.ate_rmse_m)!r}\n")
        self.file.close()


@hookimpl
def register_sinks(register):
    register(PoseCsv)
