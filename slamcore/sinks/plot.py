"""trajectory.png and diagnostics.png (`output.sinks.plot`): the map (estimate, ground truth, dead reckoning, the best
particle's landmarks), and the error, N_eff with the resampling steps and the time per block over the run;
`slamcore plot RUN_DIR` draws the same from a run's folder."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from slamcore.results import RunResult, StepRecord
from slamcore.sinks.base import Sink, SinkOptions


class PlotOptions(SinkOptions):
    """`output.sinks.plot`: the run's figures."""

    enabled: bool = Field(True, description="write trajectory.png (the map) and diagnostics.png (error, N_eff and "
                          "resampling, time per block over the steps)")


class PlotSink(Sink):
    name = "plot"
    Options = PlotOptions

    def on_start(self, info) -> None:
        self.neff: list[float] = []
        self.resampled: list[bool] = []
        self.block_ms: list[dict[str, float]] = []  # each step's timing rows, ms

    def reads_particles(self, step: int) -> bool:
        return False

    def on_step(self, record: StepRecord) -> None:
        self.neff.append(float(record.outputs.get("neff", np.nan)))
        self.resampled.append(bool(record.outputs.get("resampled", False)))
        self.block_ms.append({block: 1e3 * seconds for block, seconds in record.timing.block_s.items()})

    def on_finish(self, result: RunResult) -> None:
        if not len(result.estimate):
            return
        from slamcore.metrics import sigma_ellipses
        from slamcore.plot import FROM_RUN, RunPlotData, plot_run, reference_view, step_errors, step_series, title

        lm_mean, lm_cov, _ = result.particles.best_map()
        s = result.summary
        data = RunPlotData(result.times, result.estimate, dead_reckoning=result.dead_reckoning,
                           landmarks=lm_mean, true_landmarks=result.true_landmarks, title=title(s.dump()),
                           neff=np.asarray(self.neff) / s.particles, resampled=np.asarray(self.resampled),
                           block_ms=step_series(self.block_ms))
        if len(lm_mean) and lm_mean.shape[1] == 2:
            data.ellipses = np.column_stack(sigma_ellipses(lm_cov))
        if result.truth is not None:
            data.truth, data.error_t = result.truth, result.times
            data.error, data.error_aligned = step_errors(result.estimate, result.truth)
        elif result.at_reference is not None and len(result.at_reference.t) >= 2:
            ref = result.at_reference
            data.error_t = ref.t
            data.error, data.error_aligned, data.truth = reference_view(ref.estimate, ref.truth, s.ate_aligned)
        plot_run(self.out, data, why=FROM_RUN)
