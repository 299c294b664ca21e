"""What a run hands on: the records of a step and of a whole run, below the run, the evaluator and the sinks.

`slamcore.session.Session.step` makes a `StepRecord` a step, `slamcore.evaluate.Evaluator` a `RunResult` (with
its `RunSummary`, summary.json's schema) at the end, and sinks read both; none of them imports another for them.
Everything a sink is handed is read-only (`read_only`): the arrays of a `StepRecord` and a `RunResult`
(`__post_init__`) and the fields a `ParticleView` fetches (the filter's own arrays underneath, so a write would
change it). A sink that writes into one raises numpy's `ValueError: assignment destination is read-only` inside
its own hook, which is that sink's failure (one line naming the sink and the hook, exit 1).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, TypedDict

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from slamcore.blocks import StepInputs
from slamcore.errors import RunError
from slamcore.metrics import MAP_GATE_M
from slamcore.state import FREE

if TYPE_CHECKING:
    from slamcore.backend import FilterSpec
    from slamcore.config import RunConfig
    from slamcore.sources import Step
    from slamcore.state import ParticleSet

#: a landmark is well seen after this many observations; `map_well_seen_within_0.2m` counts those this near [m]
WELL_SEEN = 10
WITHIN_M = 0.2


class StepOutputs(TypedDict, total=False):
    """The blocks' outputs of one step (`slamcore.boundary.BLOCK_OUTPUTS` checks each): FB3's landmarks removed,
    the landmarks FB4's full map dropped, FB5's N_eff and whether it resampled."""

    removed: int
    map_drops: int
    neff: float
    resampled: bool


class HoldsFields(Protocol):
    """What a `ParticleView` reads through: the scheduler's spec, host state, `fetch`, `fetch_particle` and
    `best_particle`."""

    spec: FilterSpec
    state: ParticleSet

    def fetch(self, *names: str) -> dict[str, np.ndarray]: ...

    def fetch_particle(self, m: int, *names: str) -> dict[str, np.ndarray]: ...

    def best_particle(self) -> int: ...


@dataclass
class Observations:
    """A sensor's output for one step: z (K, 2), their landmark ids (K,) (new landmarks get fresh ids), what it
    saw for the log (`annotations`: e.g. the corners and which of them matched), and a descriptor per
    observation where it has one (a trunk's diameter)."""

    z: np.ndarray
    ids: np.ndarray | None
    annotations: dict[str, Any] = field(default_factory=dict)
    descriptors: np.ndarray | None = None  # (K,), for filter.association.descriptor_gate


@dataclass
class BlockStats:
    """Per-step records of one block."""

    compute_s: list[float] = field(default_factory=list)
    device_s: list[float] = field(default_factory=list)  # the backend's own device time, where it reports one
    transfer_s: list[float] = field(default_factory=list)
    transfer_bytes: list[int] = field(default_factory=list)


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

    def __init__(self, scheduler: HoldsFields):
        self._scheduler = scheduler

    @property
    def spec(self) -> FilterSpec:
        return self._scheduler.spec

    def fetch(self, *names: str) -> dict[str, np.ndarray]:
        """Host copies of fields (`slamcore.state.SCHEMA` names), as non-writeable views: a write raises."""
        return read_only(self._scheduler.fetch(*names))

    def best_map(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The highest-weight particle's occupied landmarks: Euclidean points (N, 2 or 3), their covariances and
        ids, through the measurement model's `points` (the camera's landmarks are rays). Only that particle's map
        is read back (`fetch_particle`), with the log weights that pick it."""
        m = self.best_particle()
        row = self.fetch_particle(m, "lm_mean", "lm_cov", "lm_anchor", "lm_id")
        used = row["lm_id"] != FREE
        points, cov = self.spec.measurement.points(row["lm_mean"][used], row["lm_cov"][used], row["lm_anchor"][used])
        return read_only((points, cov, row["lm_id"][used]))

    def fetch_particle(self, m: int, *names: str) -> dict[str, np.ndarray]:
        """Particle m's entries of fields, read-only (one particle's bytes where its backend can send one)."""
        return read_only(self._scheduler.fetch_particle(m, *names))

    def __getitem__(self, name: str) -> np.ndarray:
        """The host copy of one field."""
        return self.fetch(name)[name]

    def best_particle(self) -> int:
        """The highest-weight particle (numpy's argmax of log_weight; from a device backend's summary where it
        reduces one, so no log weights are read back)."""
        return self._scheduler.best_particle()


class NotKeptError(RunError):
    """A read of what a chunk of steps did not keep (`NotKept`, `Scheduler.fetch` inside a chunk): the run names
    the sink that read it (`slamcore.run.guarded`)."""


class NotKept(ParticleView):
    """The particle set of a step that ran inside a chunk of steps (`backends.chunk`): the device kept only the
    chunk's last state, so every read is one line (RunError, exit 1) naming the step and the chunk."""

    def __init__(self, scheduler: HoldsFields, step: int, last: int, chunk: int):
        super().__init__(scheduler)
        self._why = (f"step {step}'s particle set was not kept: the step ran in a chunk of steps, up to step {last} "
                     f"(backends.chunk: {chunk}); a sink reads the particles at the steps where its "
                     "reads_particles(step) is True, or set backends.chunk: 1")

    def _refuse(self, *_: Any) -> Any:
        raise NotKeptError(self._why)

    fetch = fetch_particle = best_map = best_particle = __getitem__ = _refuse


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
    outputs: StepOutputs  # the blocks' outputs: removed, map_drops, neff, resampled
    pose: np.ndarray  # the estimate (3,): the dominant mode's weighted mean (slamcore.pose_estimate)
    timing: StepTiming
    particles: ParticleView
    pose_cov: np.ndarray | None = None  # the estimate's covariance (3, 3); None under filter.estimate: mean
    dead_reckoning: np.ndarray | None = None  # the controls integrated from the initial pose (3,), this step's
    pose_raw: np.ndarray | None = None  # under filter.estimate_follow: the estimate before it was followed (3,)
    events: tuple[dict, ...] = ()  # the step's events (a hypothesis_change under filter.estimate_follow)

    def __post_init__(self) -> None:  # every array a sink sees is read-only (`read_only`)
        _freeze(self, ("step", "inputs", "observations", "outputs", "pose", "pose_cov", "dead_reckoning",
                       "pose_raw"))


@dataclass(frozen=True)
class RunInfo:
    """What a sink knows before the first step."""

    config: RunConfig
    config_yaml: str  # the fully resolved config, as config.yaml holds it
    spec: FilterSpec
    source_meta: dict[str, Any]  # initial pose, true landmarks, reference (`Source.metadata`)
    sensor: Any  # the run's sensor (a slamcore.sensor.Sensor), None without one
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
    #: what a sink made for the sinks that finish after it (`Sink.finish_order`), by name, as pytest's stash:
    #: "grid", the grid sink's occupancy grid (`slamcore.sinks.grid.Grid`), which the mcap sink logs on /map
    products: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:  # every array a sink sees is read-only (`read_only`)
        _freeze(self, ("times", "estimate", "dead_reckoning", "truth", "best_path", "true_landmarks",
                       "at_reference"))

    @property
    def interrupted(self) -> bool:
        return self.summary.interrupted


class RunSummary(BaseModel):
    """A run's results: summary.json, the MCAP log's summary metadata, what `slamcore run` prints."""

    model_config = ConfigDict(extra="forbid", populate_by_name=True)

    steps: int = Field(description="steps run")
    particles: int = Field(description="filter.particles")
    seed: int = Field(description="the run's seed (every backend draws the same random numbers from it)")
    backends: dict[str, str] = Field(description="block -> the backend that ran it")
    observations: int = Field(0, description="observations the filter used, over all steps")
    wall_s: float = Field(0.0, description="wall time of the steps [s] (with a live view, its waits for a viewer "
                          "and --realtime's pacing too)")
    interrupted: bool = Field(False, description="whether Ctrl-C ended the run (the steps before it are kept)")
    error: str | None = Field(None, description="the runtime failure that stopped the run, if one did")
    ate_rmse_m: float | None = Field(None, description="RMSE of the estimate's position against the ground truth "
                                     "(or the reference, after SE(2) alignment when `ate_aligned`)")
    ate_aligned: bool = Field(False, description="whether ate_rmse_m was taken after an SE(2) alignment")
    ate_se2_aligned_rmse_m: float | None = Field(None, description="the same after the best SE(2) alignment: the "
                                                 "trajectory's shape error, without the error of its frame")
    alignment_rotation_deg: float | None = Field(None, description="the rotation of that alignment [deg]: how far "
                                                 "the estimate's frame turned from the truth's")
    dead_reckoning_ate_rmse_m: float | None = Field(None, description="the odometry alone, measured as ate_rmse_m")
    best_path_ate_rmse_m: float | None = Field(None, description="the final best particle's path, as ate_rmse_m "
                                               "(output.best_path)")
    best_path_se2_aligned_rmse_m: float | None = Field(None, description="the same path after its own best SE(2) "
                                                       "alignment: one hypothesis's shape error")
    max_jump_m: float | None = Field(0.0, description="the largest step of the estimate beyond its odometry [m]")
    raw_ate_rmse_m: float | None = Field(None, description="under filter.estimate_follow: ate_rmse_m of the "
                                         "estimate before it was followed (/slam/pose_raw)")
    raw_ate_se2_aligned_rmse_m: float | None = Field(None, description="the same for ate_se2_aligned_rmse_m")
    raw_max_jump_m: float | None = Field(None, description="the same for max_jump_m")
    hypothesis_changes: int | None = Field(None, description="under filter.estimate_follow: the hypothesis_change "
                                           "events on /slam/events (catch-ups of the followed answer)")
    map_rmse_m: float | None = Field(None, description="RMSE of the best particle's landmarks against the true ones, "
                                     "matched by id under known association (filter.association.method: known); "
                                     "otherwise by position: one to one, each pair within "
                                     f"{MAP_GATE_M:g} m, the matching of least squared distance (on the "
                                     "SE(2)-aligned map when there is an alignment)")
    map_se2_aligned_rmse_m: float | None = Field(None, description="map_rmse_m after the trajectory's SE(2) "
                                                 "alignment (the map's shape error, without its frame's)")
    map_landmarks: int | None = Field(None, description="landmarks in map_rmse_m (those matched to a true one)")
    map_well_seen: int | None = Field(None, description=f"the best particle's landmarks seen more than {WELL_SEEN} "
                                      "times")
    map_well_seen_within: float | None = Field(None, alias="map_well_seen_within_0.2m",
                                               description=f"the share of those within {WITHIN_M} m of the truth")
    matches: int | None = Field(None, description="a rendered source: the sensor's matches to known landmarks")
    matches_correct: float | None = Field(None, description="the share of matches on the landmark's own point")
    pose_nees_mean: float | None = Field(None, description="the mean over steps of the pose NEES e^T P^-1 e (e "
                                         "the estimate's error, heading wrapped; P its covariance): 3 when the "
                                         "filter is consistent; null without true poses or a covariance")
    pose_nees_median: float | None = Field(None, description="the median over steps of the same (2.37 for a "
                                           "consistent filter: the median of chi-squared with 3 degrees)")
    resamples: int = Field(0, description="steps FB5 resampled")
    map_drops: int = Field(0, description="new landmarks that replaced the least-seen ones in a full map")
    block_ms: dict[str, float] = Field(description="median ms a step of each block (under backends.sync: step, "
                                       "what issuing it cost the host: the device runs it after), over the steps "
                                       "it ran on its own; one_call: of the steps whose blocks went in one call")
    block_steps: dict[str, int] = Field(default_factory=dict, description="the steps each block_ms figure is the "
                                        "median of (the blocks' own: 1 where the others went in one call)")
    chunks: int = Field(0, description="calls that ran several steps at once (backends.chunk)")
    chunk_steps: int = Field(0, description="the steps those calls ran")
    chunks_declined: int = Field(0, description="chunks the backend declined to run at once (it ran their steps "
                                 "one at a time)")
    transfer_ms: dict[str, float] = Field(description="median ms a step of each block's transfers, and of readbacks")
    transfer_bytes: int = Field(description="bytes moved between host and backends, all steps")
    transfer_bytes_by_block: dict[str, int]
    non_finite: list[str] = Field(default_factory=list, description="the figures that were not finite (NaN or "
                                  "infinite) and are written as null: summary.json is always strict JSON")

    def dump(self) -> dict[str, Any]:
        """The summary as summary.json writes it: strict JSON (`json.dumps(..., allow_nan=False)` holds), every
        figure that is not finite written as null and named in `non_finite`."""
        data = self.model_dump(mode="json", by_alias=True)
        named: list[str] = list(data.get("non_finite") or [])

        def clean(value: Any, key: str) -> Any:
            if isinstance(value, float) and not math.isfinite(value):
                named.append(key)
                return None
            if isinstance(value, dict):
                return {k: clean(v, f"{key}.{k}" if key else str(k)) for k, v in value.items()}
            if isinstance(value, list):
                return [clean(v, f"{key}[{i}]") for i, v in enumerate(value)]
            return value

        data = clean(data, "")
        data["non_finite"] = list(dict.fromkeys(named))
        return data


@dataclass
class AtReference:
    """What an ATE against a reference of its own times (GPS) compares: the reference's fixes inside the run's
    span, in the reference's own frame, and the estimate moved to the point the reference measures, linearly
    interpolated at those times (the run's frame). trajectory_at_reference.tum and groundtruth.tum hold them, so
    that evo and `slamcore eval` reproduce the summary from the files."""

    t: np.ndarray  # (N,)
    truth: np.ndarray  # (N, 2)
    estimate: np.ndarray  # (N, 3), heading the estimate's
    point: tuple[float, float]  # the vehicle-fixed point the reference measures
    alignment: np.ndarray | None = None  # the SE(2) fit, estimate's frame -> the reference's (two fixes or more)


__all__ = ["AtReference", "BlockStats", "HoldsFields", "NotKept", "NotKeptError", "Observations", "ParticleView",
           "RunInfo", "RunResult", "RunSummary", "StepOutputs", "StepRecord", "StepTiming", "read_only"]
