"""The backend contract: what every compute backend plugin implements.

A backend runs any subset of the blocks. The scheduler binds it to a run (`bind`), moves fields to and from it
(`upload`, `download`) and runs blocks on it (`run`). A `host_resident` backend computes on the host arrays
themselves, so moving a field to it is free.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from slamcore.blocks import StepInputs
from slamcore.config import describe_validation_error
from slamcore.errors import ConfigError, RunError
from slamcore.models import MeasurementModel, MotionModel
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
    map_full: Literal["drop_least_seen", "error"] = "drop_least_seen"
    resampling: Literal["systematic", "stratified", "multinomial", "residual"] = "systematic"
    resampling_threshold: float = 0.5

    @property
    def dim(self) -> int:
        return self.measurement.dim

    @property
    def anchor_dim(self) -> int:
        return self.measurement.anchor_dim

    @property
    def desc_dim(self) -> int:
        return 0 if self.descriptor_gate is None else 1


def model_constants(spec: FilterSpec) -> dict[str, int | float]:
    """The run's constants a device backend compiles in (OpenCL -D macros, GLSL #defines): sizes (LD the landmark
    dimension, LA the anchor's), the motion model's parameters (MOTION 1 diff_drive, 2 unicycle, 3 ackermann), the
    measurement model's (CAMERA 0 range-bearing, 1 camera; the other model's constants take its defaults, so that
    every source compiles), association and existence settings. Q0, Q1: the diagonal of the observation noise Q."""
    from slamcore.models import Ackermann, Camera, DiffDrive, RangeBearing, Unicycle

    meas, motion = spec.measurement, spec.motion
    rb = meas if isinstance(meas, RangeBearing) else RangeBearing()
    cam = meas if isinstance(meas, Camera) else Camera()
    q0, q1 = np.diag(meas.Q)
    mount = cam.mount()
    return {
        "M": spec.particles, "L": spec.capacity, "E": spec.desc_dim, "LD": meas.dim, "LA": meas.anchor_dim,
        "MOTION": {DiffDrive: 1, Unicycle: 2, Ackermann: 3}[type(motion)],
        "SCALE0": float(motion.scale[0]), "SCALE1": float(motion.scale[1]),
        "TRACK_WIDTH": float(getattr(motion, "track_width", 1.0)),
        "WHEELBASE": float(getattr(motion, "wheelbase", 1.0)),
        "ENC_OFFSET": float(getattr(motion, "encoder_offset", 0.0)),
        "Q0": float(q0), "Q1": float(q1),
        "CAMERA": int(isinstance(meas, Camera)),
        "OX": float(rb.offset[0]), "OY": float(rb.offset[1]), "YAW": float(rb.offset[2]),
        "MAX_RANGE2": float(rb.max_range**2), "MIN_RANGE2": float(rb.min_range**2),
        "LIMITED_FOV": int(rb.fov_deg < 360),
        "COS_HALF_FOV": float(np.cos(np.deg2rad(rb.fov_deg) / 2)),
        "CU": float(cam.cu), "CV": float(cam.cv), "FKU": float(cam.fku), "FKV": float(cam.fkv),
        "WIDTH_PX": float(cam.width), "HEIGHT_PX": float(cam.height_px),
        "CAM_X": float(cam.x), "CAM_Y": float(cam.y), "CAM_H": float(cam.height),
        "CAM_YAW": float(np.deg2rad(cam.yaw_deg)),
        **{f"MNT{i}{j}": float(mount[i, j]) for i in range(3) for j in range(3)},  # Ry(pitch) B
        "RHO0": float(cam.rho0), "SIGMA_RHO2": float(cam.sigma_rho**2), "MIN_DEPTH": float(cam.min_depth),
        "ASSOC_ML": int(spec.association == "ml"), "LOG_P0": float(np.log(spec.new_landmark_p)),
        "HAS_GATE": int(spec.gate_chi2 is not None), "GATE_CHI2": float(spec.gate_chi2 or 0.0),
        "DESC_GATE": float(spec.descriptor_gate or 0.0),
        "EXIST_INIT": spec.existence_initial, "EXIST_MISS": spec.existence_miss,
    }


def reading_terms(motion, controls: np.ndarray) -> tuple[np.ndarray, ...]:
    """FB1's particle-independent terms of a step's control readings, as float32 arrays for a device kernel:
    the readings (n, 3), their noise std (n, 2), the noise-free (delta_s, delta_theta) (n, 2) and its Jacobian in
    the readings (n, 4), row-major."""
    u = np.asarray(controls, np.float64).reshape(-1, 3)
    if not len(u):
        return tuple(np.zeros((0, k), np.float32) for k in (3, 2, 2, 4))
    ds, dth = motion.displacement(u)
    return tuple(a.astype(np.float32) for a in (u, motion.control_std(u), np.column_stack([ds, dth]),
                                                 motion.displacement_jacobian(u).reshape(-1, 4)))


def to_particle_fastest(a: np.ndarray, dtype: type) -> np.ndarray:
    """A host field (M, r...) in the device layout of the OpenCL and OpenGL backends: (r..., M), contiguous, so
    that consecutive work-items (particles) read consecutive addresses."""
    return np.ascontiguousarray(np.moveaxis(np.asarray(a, dtype), 0, -1))


def from_particle_fastest(dev: np.ndarray, shape: tuple[int, ...], host_dtype: np.dtype) -> np.ndarray:
    """The inverse of `to_particle_fastest`: device data (any shape, r... x M elements) as the host field `shape`."""
    return np.moveaxis(np.asarray(dev).reshape(tuple(shape[1:]) + tuple(shape[:1])), -1, 0).astype(host_dtype)


def observation_arrays(spec: FilterSpec, inputs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A step's observations as a device backend sends them: z (K, 2) float32, the ids of `first_ids` (K,) int64
    under known association (empty otherwise) and the descriptors (K,) float32 under a descriptor gate (else
    empty)."""
    K = inputs.K
    z = np.asarray(inputs.z, np.float32).reshape(K, 2)
    ids = first_ids(inputs.ids, K if spec.association == "known" else 0)
    use_desc = spec.desc_dim and inputs.desc is not None
    desc = np.asarray(inputs.desc, np.float32).reshape(K) if use_desc else np.zeros(0, np.float32)
    return z, ids, desc


def first_ids(ids: np.ndarray | None, K: int) -> np.ndarray:
    """Known-id association's ids as a device kernel takes them: (K,) int64, -1 where an id repeats an earlier one
    or is negative (those observations are ignored, as the reference does)."""
    out = np.full(K, -1, np.int64)
    if ids is not None and K:
        raw = np.asarray(ids, np.int64)
        _, first = np.unique(raw, return_index=True)
        out[first] = np.where(raw[first] >= 0, raw[first], -1)
    return out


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


class BackendOptions(BaseModel):
    """Base of a backend's options (`backends.options.NAME`). A backend with options subclasses it and names the
    subclass as its `Options`; a key its model does not declare is refused."""

    model_config = ConfigDict(extra="forbid")


class Backend:
    """Base class of backends. Subclasses set `name` and `blocks`, and implement the methods below."""

    name: ClassVar[str] = ""
    blocks: ClassVar[frozenset[str]] = frozenset()
    host_resident: ClassVar[bool] = False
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

    def download(self, name: str) -> np.ndarray:
        """Return the device copy of field `name` as a host array of the schema's host dtype."""
        raise NotImplementedError

    def run(self, block: str, inputs: StepInputs) -> dict[str, Any]:
        """Run one block on the current device copies; return its small outputs (FB5: neff, resampled)."""
        raise NotImplementedError

    def download_particle(self, name: str, m: int) -> np.ndarray | None:
        """Particle m's entries of field `name` (the field's shape without M, host dtype), or None (the default)
        to have the scheduler download the whole field. A device backend implements it so that a sensor adapter
        that reads one particle's map (the camera's matching) moves that particle's bytes, not M times them."""
        return None

    def estimate(self) -> np.ndarray | None:
        """The weighted mean pose (x, y, theta; circular mean of theta) computed where the particles are, or None
        (the default) to have the scheduler download pose and log_weight and compute it on the host. Called only
        when this backend holds the newest pose and log_weight."""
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
