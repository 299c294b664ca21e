"""A third-party sink: the mean pose and N_eff of every step in `pose.csv` beside the run's other files."""

from __future__ import annotations

from slamcore import hookimpl
from slamcore.sinks import RunInfo, RunResult, Sink, StepRecord


class PoseCsv(Sink):
    name = "pose_csv"

    @classmethod
    def wants(cls, config, out) -> bool:
        return out is not None

    def on_start(self, info: RunInfo) -> None:
        self.file = open(self.out / "pose.csv", "w")  # noqa: SIM115 (closed in on_finish)
        self.file.write("step,t,x,y,theta,neff\n")

    def on_step(self, record: StepRecord) -> None:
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
