"""trajectory.png (`output.plot`): the estimate, ground truth, dead reckoning and the best particle's map."""

from __future__ import annotations

from slamcore.sinks import RunResult, Sink


class PlotSink(Sink):
    name = "plot"

    @classmethod
    def wants(cls, config, out) -> bool:
        return out is not None and config.output.plot

    def on_finish(self, result: RunResult) -> None:
        if not len(result.estimate):
            return
        from slamcore.plot import plot_run

        lm_mean, lm_cov, _ = result.particles.best_map()
        s = result.summary
        title = f"{s.steps} steps, {s.particles} particles"
        if s.ate_rmse_m is not None:
            title += f", ATE {s.ate_rmse_m:.3f} m (dead reckoning {s.dead_reckoning_ate_rmse_m:.3f} m)"
        truth = result.truth if result.truth is not None else (result.reference[1] if result.reference else None)
        plot_run(self.out / "trajectory.png", result.estimate, truth, result.dead_reckoning, lm_mean, lm_cov,
                 result.true_landmarks, title)
