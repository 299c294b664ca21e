"""Sinks: everything that writes or shows a run's results (docs/architecture.md, "The flow of a step").

A sink sees the run through three calls: `on_start(info)` before the first step, `on_step(record)` after each
step, `on_finish(result)` once at the end (also after a failure or an interrupt, with the steps done). It gets a
read-only `StepRecord` and a `ParticleView` to fetch host copies of fields, never the scheduler. Sinks are plugins:
the hook `register_sinks` registers a `Sink` subclass, and every run builds those whose `wants(cfg, out)` is true.

**Read-only, in one place (`read_only`).** Every array a sink is handed is a non-writeable view: the fields
`ParticleView` fetches and `best_map` returns (the scheduler's own arrays underneath, so a write would change the
filter), and every array of a `StepRecord` and a `RunResult` (`__post_init__`: the step, its inputs, the
observations, the outputs, the estimate; the result's trajectories). A sink that writes into one raises numpy's
`ValueError: assignment destination is read-only` inside its own hook, which is that sink's failure (one line naming
the sink and the hook, exit 1); nothing of the filter or of what the other sinks see changes.

**The order of `on_finish` (`finish_order`).** Sinks finish in ascending `finish_order` (registration order among
equals): every sink that records no summary first (0), then run.mcap (1), then the files sink, which writes
summary.json, last (2). A sink whose `on_finish` fails puts its error into `result.summary.error` (when the run has
no error of its own) before the next one finishes, so the run.mcap and summary.json written after it record the
error the run ends with (`slamcore.run.finish`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from slamcore.blocks import StepInputs

if TYPE_CHECKING:
    from slamcore.backend import FilterSpec
    from slamcore.config import RunConfig
    from slamcore.evaluate import AtReference, RunSummary
    from slamcore.scheduler import BlockStats, Scheduler
    from slamcore.sensor import Observations, Sensor
    from slamcore.sources import Step


def read_only(value: Any) -> Any:
    """`value` as a sink may see it: an array as a non-writeable view of it (no copy), a dict, list, tuple or
    dataclass instance with its items so (a new container; the original is left as it is); anything else as it is."""
    if isinstance(value, np.ndarray):
        view = value.view()
        view.flags.writeable = False
        return view
    if isinstance(value, dict):
        return {k: read_only(v) for k, v in value.items()}
    if type(value) in (list, tuple):
        return type(value)(read_only(v) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        changed = {f.name: read_only(getattr(value, f.name)) for f in dataclasses.fields(value) if f.init}
        return dataclasses.replace(value, **changed)
    return value


def _freeze(obj: Any, names: tuple[str, ...]) -> None:
    for name in names:
        object.__setattr__(obj, name, read_only(getattr(obj, name)))


class ParticleView:
    """Read-only access to the particle set for sinks: non-writeable views of the host copies of fields
    (`read_only`), fetched from the backend that holds the newest copy (counted under the `readback` transfer
    row)."""

    def __init__(self, scheduler: Scheduler):
        self._scheduler = scheduler

    @property
    def spec(self) -> FilterSpec:
        return self._scheduler.spec

    def fetch(self, *names: str) -> dict[str, np.ndarray]:
        """Host copies of fields (`slamcore.state.SCHEMA` names), as non-writeable views: a write raises."""
        return read_only(self._scheduler.fetch(*names))

    def best_map(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The highest-weight particle's occupied landmarks: Euclidean points (N, 2 or 3), their covariances and
        ids (`ParticleSet.best_points`)."""
        self.fetch("lm_mean", "lm_cov", "lm_anchor", "lm_id", "log_weight")
        return read_only(self._scheduler.state.best_points(self.spec.measurement))

    def __getitem__(self, name: str) -> np.ndarray:
        """The host copy of one field."""
        return self.fetch(name)[name]

    def best_particle(self) -> int:
        return int(np.argmax(self.fetch("log_weight")["log_weight"]))


@dataclass(frozen=True)
class StepTiming:
    """One step's per-block figures: host seconds of each block, seconds and bytes of its transfers."""

    block_s: dict[str, float]
    transfer_s: dict[str, float]
    transfer_bytes: dict[str, int]


@dataclass(frozen=True)
class StepRecord:
    """What a sink sees of one step."""

    step: Step  # the source's step, raw data (image, scans, points) included
    inputs: StepInputs  # as the filter used them (with the sensor's observations)
    observations: Observations | None  # the sensor's output, None without a sensor
    outputs: dict[str, Any]  # the blocks' outputs: removed, map_drops, neff, resampled
    pose: np.ndarray  # the estimate (3,): the dominant mode's weighted mean (slamcore.pose_estimate)
    timing: StepTiming
    particles: ParticleView
    pose_cov: np.ndarray | None = None  # the estimate's covariance (3, 3); None under filter.estimate: mean

    def __post_init__(self) -> None:  # every array a sink sees is read-only (`read_only`)
        _freeze(self, ("step", "inputs", "observations", "outputs", "pose", "pose_cov"))


@dataclass(frozen=True)
class RunInfo:
    """What a sink knows before the first step."""

    config: RunConfig
    config_yaml: str  # the fully resolved config, as config.yaml holds it
    spec: FilterSpec
    source_meta: dict[str, Any]  # initial pose, true landmarks, reference (slamcore.record.writer.source_metadata)
    sensor: Sensor | None
    version: str
    expected_steps: int | None = None  # the steps the run will take, when the source knows (Source.length)


@dataclass
class RunResult:
    """A finished run: its summary, its trajectories (times (N,), poses (N, 3)) and the final particle set."""

    summary: RunSummary
    times: np.ndarray
    estimate: np.ndarray  # the estimate a step (slamcore.pose_estimate)
    dead_reckoning: np.ndarray
    truth: np.ndarray | None  # the ground truth at the steps' times, when the source has it with every step
    best_path: np.ndarray | None  # the final best particle's path (output.best_path)
    true_landmarks: np.ndarray | None
    particles: ParticleView
    stats: dict[str, BlockStats] = field(default_factory=dict)  # the scheduler's per-block records
    at_reference: AtReference | None = None  # what an ATE against a reference of its own times scored

    def __post_init__(self) -> None:  # every array a sink sees is read-only (`read_only`)
        _freeze(self, ("times", "estimate", "dead_reckoning", "truth", "best_path", "true_landmarks",
                       "at_reference"))

    @property
    def interrupted(self) -> bool:
        return self.summary.interrupted


class Sink:
    """Base class of sinks. Subclasses set `name`, say in `wants` whether a run needs them, and override the
    calls they use; `self.config` is the run's config and `self.out` its output folder (None without one)."""

    name: ClassVar[str] = ""
    #: whether the sink writes files into the output folder (a run with --out and no such sink is refused)
    writes_files: ClassVar[bool] = True
    #: when `on_finish` is called, in ascending order: 0 for a sink that records no summary, 1 for run.mcap, 2 for
    #: the files sink (summary.json), so the sinks that record the summary see an earlier sink's failure
    finish_order: ClassVar[int] = 0

    def __init__(self, config: RunConfig, out: Path | None):
        self.config = config
        self.out = out

    @classmethod
    def wants(cls, config: RunConfig, out: Path | None) -> bool:
        """Whether this run needs the sink (default: when it has an output folder)."""
        return out is not None

    def on_start(self, info: RunInfo) -> None:
        """Before the first step."""

    def on_step(self, record: StepRecord) -> None:
        """After each step."""

    def on_finish(self, result: RunResult) -> None:
        """Once, after the last step (also after a failure or an interrupt: `result.summary` says which)."""


__all__ = ["ParticleView", "RunInfo", "RunResult", "Sink", "StepRecord", "StepTiming", "read_only"]
