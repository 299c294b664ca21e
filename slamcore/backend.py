"""The backend contract: what every compute backend plugin implements.

A backend runs any subset of the blocks. The scheduler binds it to a run (`bind`), moves fields to and from it
(`upload`, `download`) and has it compute blocks (`compute`). A `host_resident` backend computes on the host arrays
themselves, so moving a field to it is free.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import ConfigDict, ValidationError

from slamcore.blocks import StepInputs
from slamcore.config import describe_validation_error
from slamcore.errors import ConfigError, RunError
from slamcore.models import MeasurementModel, MotionModel
from slamcore.pose_estimate import ParticleSummary
from slamcore.schema import Checked
from slamcore.state import ParticleSet


@dataclass(frozen=True)
class Availability:
    """Whether a backend can run on this machine, and why (not)."""

    ok: bool
    reason: str


@dataclass(frozen=True)
class FilterSpec:
    """Everything about a run that does not change from step to step."""

    particles: int
    capacity: int
    motion: MotionModel
    measurement: MeasurementModel
    seed: int = 0
    association: Literal["known", "ml"] = "known"
    new_landmark_p: float = 1e-3
    existence_initial: int = 1
    existence_miss: int = 1
    gate_chi2: float | None = None
    descriptor_gate: float | None = None
    association_order: Literal["sequential", "best_first"] = "sequential"
    association_joint: bool = False
    map_full: Literal["drop_least_seen", "error"] = "drop_least_seen"
    resampling: Literal["systematic", "stratified", "multinomial", "residual"] = "systematic"
    resampling_threshold: float = 0.5
    weights: Literal["joint", "per_observation"] = "joint"

    @property
    def dim(self) -> int:
        return self.measurement.dim

    @property
    def anchor_dim(self) -> int:
        return self.measurement.anchor_dim

    @property
    def desc_dim(self) -> int:
        return 0 if self.descriptor_gate is None else 1


#: the best particle's fields a chunk of steps keeps of each step (`KeptStep.rows`): what the health check reads
KEPT_ROWS = ("pose_cov", "lm_cov", "lm_mean", "lm_id")


@dataclass(frozen=True)
class KeptStep:
    """What a backend keeps of each step of a chunk (`Backend.compute_steps`): the step's particle summary, read
    back with the chunk's wait (None where `particle_summary` would give none), and `particles()`, host copies of
    its `pose` (M, 3) and `log_weight` (M,) as {name: array}, read when first asked for (the estimate clusters them
    where the summary cannot, the health check reads them where the summary counts a non-finite particle), valid
    until the backend's next call that launches anything; and `best`, the step's highest-weight particle (numpy's
    argmax of its log_weight), with its `rows` of KEPT_ROWS (the fields the health check reads of it), read
    back with the chunk, so that every step's health is checked as a step at a time checks it."""

    summary: ParticleSummary | None
    particles: Callable[[], dict[str, np.ndarray]]
    best: int
    rows: dict[str, np.ndarray]


class Deferred:
    """A block's output that its backend has only once the device has run the block: `value()` reads it back (and
    raises what the block found, such as a full map under `map_full: error`). A pipelined backend returns them so
    that a step needs one read-back, at its end; `resolve` replaces them by their values."""

    def __init__(self, read: Callable[[], Any]):
        self._read = read
        self._done = False
        self._value: Any = None

    def value(self) -> Any:
        if not self._done:
            self._value, self._done = self._read(), True
        return self._value


def resolve(outputs: dict[str, Any]) -> dict[str, Any]:
    """Block outputs with every Deferred replaced by its value."""
    return {k: v.value() if isinstance(v, Deferred) else v for k, v in outputs.items()}


def map_full_error(step: int, particle: int, capacity: int) -> RunError:
    """The error of FB4 under `filter.map_full: error` when a particle's map has no room for a new landmark."""
    return RunError(f"map full at step {step}: particle {particle} has {capacity} landmarks "
                    f"(filter.map_capacity={capacity}); raise filter.map_capacity or set filter.map_full: "
                    "drop_least_seen")


def checked_map_drops(spec: FilterSpec, step: int, drops: int, first: int) -> int:
    """FB4's `map_drops` output: `drops` new landmarks found no slot, `first` the first particle that dropped one.
    Under `filter.map_full: error` any drop stops the run instead (`map_full_error`); every backend's FB4 reports
    through this, so they all stop alike."""
    if drops and spec.map_full == "error":
        raise map_full_error(step, first, spec.capacity)
    return drops


def missing_methods(cls: type) -> list[str]:
    """The methods of the backend contract that backend class `cls` leaves to `Backend`, which only raises
    NotImplementedError: `compute` always, `upload` and `download` unless it is `host_resident` (the scheduler and
    the conformance suite then move nothing to it: it computes on the host arrays it was bound to)."""
    need = ["compute"] + ([] if getattr(cls, "host_resident", False) else ["upload", "download"])
    return [m for m in need if getattr(cls, m, None) is getattr(Backend, m)]


def lacks_line(cls: type) -> str | None:
    """One line saying what backend class `cls` lacks (`missing_methods`), or None when it lacks nothing."""
    missing = missing_methods(cls)
    if not missing:
        return None
    calls = ", ".join(f"{m}()" for m in missing)
    moves = not getattr(cls, "host_resident", False) and ("upload" in missing or "download" in missing)
    hint = " (or set host_resident = True if it computes on the host arrays themselves)" if moves else ""
    return (f"backend '{getattr(cls, 'name', cls.__name__)}' does not implement {calls} of slamcore.Backend; "
            f"implement {'it' if len(missing) == 1 else 'them'}{hint}")


class BackendOptions(Checked):
    """Base of a backend's options (`backends.options.NAME`). A backend with options subclasses it and names the
    subclass as its `Options`; a key its model does not declare is refused."""

    model_config = ConfigDict(extra="forbid")


class Backend:
    """Base class of backends. Subclasses set `name` and `blocks`, and implement the methods below."""

    name: ClassVar[str] = ""
    blocks: ClassVar[frozenset[str]] = frozenset()
    host_resident: ClassVar[bool] = False
    #: whether `slamcore bench` quotes speedups against this backend by default (the paper's multi-core CPU)
    speedup_baseline: ClassVar[bool] = False
    description: ClassVar[str] = ""
    Options: ClassVar[type[BackendOptions]] = BackendOptions

    def __init__(self, options: Mapping[str, Any] | BackendOptions | None = None):
        self.options = self.parse_options(options)
        # True when the scheduler finishes once a step (backends.sync: step), set before bind: a backend may then
        # queue blocks without waiting, fuse them, return Deferred outputs and decide on the device what would
        # otherwise need a read-back (FB5's resample or not); every download, upload and finish() still sees
        # the blocks run so far
        self.pipelined = False
        self.launches = 0  # kernels launched so far (device backends count them; the bench reports them a step)
        self.io_bytes = 0  # step inputs sent and small results read back since take_input_bytes last ran

    @classmethod
    def parse_options(cls, options: Mapping[str, Any] | BackendOptions | None) -> BackendOptions:
        """`options` validated by `cls.Options`; a bad or unknown key is a ConfigError of one line naming it."""
        if isinstance(options, cls.Options):
            return options
        try:
            return cls.Options.model_validate(dict(options or {}))
        except ValidationError as exc:
            raise ConfigError(f"config: {describe_validation_error(exc, f'backends.options.{cls.name}.', cls.Options)}"
                              ) from None

    @classmethod
    def availability(cls) -> Availability:
        """Whether this backend can run here; the reason is shown by `slamcore plugins`."""
        return Availability(True, "")

    def refuses(self, block: str, spec: FilterSpec) -> str | None:
        """Why this backend cannot run `block` for a run of `spec` (a model it has no kernels for), or None. The
        scheduler asks before the run starts and refuses the config with the reason (exit 2)."""
        return None

    def bind(self, spec: FilterSpec, state: ParticleSet) -> None:
        """Prepare for a run: allocate device copies of the fields for `state.dims`."""
        self.spec = spec
        self.state = state

    def begin_step(self, inputs: StepInputs) -> None:
        """A step starts: reallocate the step fields (`assoc`, shape (M, K)) for `inputs.K` observations."""

    def upload(self, name: str, array: np.ndarray) -> None:
        """Make the device copy of field `name` equal to the host array."""
        raise NotImplementedError

    def upload_uniform(self, name: str, array: np.ndarray) -> int | None:
        """Make the device copy of field `name` equal to the host `array`, whose particles all hold the same value
        (the initial state, before any block wrote it): a backend may send one particle's value and repeat it on
        the device. Returns the bytes it sent, or None where it sent the whole array (by default, with `upload`)."""
        self.upload(name, array)
        return None

    def download(self, name: str) -> np.ndarray:
        """Return the device copy of field `name` as a host array of the schema's host dtype."""
        raise NotImplementedError

    def compute(self, block: str, inputs: StepInputs) -> dict[str, Any]:
        """Compute one block on the current device copies; return its small outputs (FB5: neff, resampled)."""
        raise NotImplementedError

    def compute_step(self, inputs: StepInputs) -> dict[str, dict[str, Any]] | None:
        """Every block of a step in one call, in the pipeline's order, on the current device copies: each block's
        outputs as `compute` would return them (`Deferred` ones included), by block name; or None (the default) to
        have the scheduler run the blocks one by one. The scheduler calls it only under `backends.sync: step`,
        when this backend runs every block and holds the newest copy of every field the step reads, after
        `begin_step`; nothing comes between the blocks (no sensor observes), so the backend may issue them as it
        likes: its answer must be the blocks' own."""
        return None

    def compute_steps(self, steps: list[StepInputs]) -> list[dict[str, dict[str, Any]]] | None:
        """Several whole steps in one call (`backends.chunk`), each as `compute_step` would issue it, one after the
        other on the device, with no wait between them: each step's outputs by block name, in order; or None (the
        default) to have the scheduler make one call a step. Called where `compute_step` would be, after
        `begin_step` of the first step; each output a step reads back (`Deferred`) must read that step's own
        values once the backend has finished, not the last step's. After `finish`, `kept_steps` gives what it
        kept of each step."""
        return None

    def kept_steps(self) -> list[KeptStep] | None:
        """After `finish` of a `compute_steps` call: what it kept of each of its steps (`KeptStep`), in order, as
        `particle_summary` and `download` would have given them right after that step. A backend that implements
        `compute_steps` implements this."""
        return None

    def download_particle(self, name: str, m: int) -> np.ndarray | None:
        """Particle m's entries of field `name` (the field's shape without M, host dtype), or None (the default)
        to have the scheduler download the whole field. A device backend implements it so that a sensor adapter
        that reads one particle's map (the camera's matching) moves that particle's bytes, not M times them."""
        return None

    def download_particle_fields(self, m: int, names: tuple[str, ...]) -> dict[str, np.ndarray] | None:
        """Particle m's entries of several fields, each as `download_particle` gives it, or None (the default) to
        have the scheduler ask `download_particle` for each. A device backend implements it so that the fields
        come back with one wait (the health check reads four of the best particle's every step)."""
        return None

    def mean_pose(self) -> np.ndarray | None:
        """The weighted mean pose (x, y, theta; circular mean of theta) computed where the particles are, or None
        (the default) to have the scheduler download pose and log_weight and compute it on the host. Called only
        when this backend holds the newest pose and log_weight."""
        return None

    def particle_summary(self) -> ParticleSummary | None:
        """The particle set's summary (`slamcore.pose_estimate.ParticleSummary`: the weights' moments about
        particle 0's pose, the box of the poses, the non-finite count, the best particle) reduced where the
        particles are, or None (the default) to have the scheduler download pose and log_weight. Called only when
        this backend holds the newest pose and log_weight; what it returns stands for them until a block writes
        either, so the estimate, the health check and the best particle read a few hundred bytes a step."""
        return None

    def take_device_seconds(self) -> dict[str, float]:
        """The device's own time (from the backend's events: OpenCL profiling, GL timer queries) spent on each block
        since the last call, by block name; empty (the default) when the backend cannot tell. Called by the
        scheduler once a step, after `finish()`."""
        return {}

    def device_nbytes(self, name: str, state: ParticleSet) -> int:
        """Bytes one move of field `name` carries (the scheduler counts them): the host copy's size unless the
        device stores it narrower (float32)."""
        return state.nbytes(name)

    def take_input_bytes(self) -> int:
        """Bytes of step inputs (controls, observations) sent and small results read back since the last call;
        the scheduler adds them to the block that just ran. Backends add what they move to `self.io_bytes`."""
        n, self.io_bytes = self.io_bytes, 0
        return n

    def finish(self) -> None:
        """Wait until queued work is done (the scheduler calls this before it stops a block's clock)."""

    def close(self) -> None:
        """Release device resources."""
