"""Sinks: everything that writes or shows a run's results (docs/architecture.md, "The flow of a step").

A sink sees the run through three calls: `on_start(info)` before the first step, `on_step(record)` after each
step, `on_finish(result)` once at the end (also after a failure or an interrupt, with the steps done). It gets a
read-only `StepRecord` and a `ParticleView` to fetch host copies of fields, never the scheduler. Sinks are plugins:
the hook `register_sinks` registers a `Sink` subclass, and every run builds those whose `wants(cfg, out)` is true.

What a sink is handed (`StepRecord`, `RunInfo`, `RunResult`, `ParticleView`) is defined in `slamcore.results`,
read-only, and re-exported here for sink authors; the base class is `slamcore.sinks.base.Sink`.

**The order of `on_finish` (`finish_order`).** Sinks finish in ascending `finish_order` (registration order among
equals): every sink that records no summary first (0), then run.mcap (1), then the files sink, which writes
summary.json, last (2). A sink whose `on_finish` fails puts its error into `result.summary.error` (when the run has
no error of its own) before the next one finishes, so the run.mcap and summary.json written after it record the
error the run ends with (`slamcore.run.finish`).

**What a sink hands to a later one (`RunResult.products`).** A dict, as pytest's stash: a sink puts what it made
under a documented name for the sinks that finish after it, which read it with `.get` (so they work without it).
`"grid"`: the grid sink's `slamcore.sinks.grid.Grid`, logged by the mcap sink on `/map`.
"""

from slamcore.results import ParticleView, RunInfo, RunResult, StepRecord, StepTiming, read_only
from slamcore.sinks.base import Sink, SinkOptions

__all__ = ["ParticleView", "RunInfo", "RunResult", "Sink", "SinkOptions", "StepRecord", "StepTiming", "read_only"]
