"""The backend contract: what every compute backend plugin implements.

A backend runs any subset of the blocks. The scheduler binds it to a run (`bind`), moves fields to and from it
(`upload`, `download`) and runs blocks on it (`run`). A `host_resident` backend computes on the host arrays
themselves, so moving a field to it is free.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from slamcore.blocks import StepInputs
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


class Backend:
    """Base class of backends. Subclasses set `name` and `blocks`, and implement the methods below."""

    name: ClassVar[str] = ""
    blocks: ClassVar[frozenset[str]] = frozenset()
    host_resident: ClassVar[bool] = False
    description: ClassVar[str] = ""

    def __init__(self, options: dict[str, Any] | None = None):
        self.options = dict(options or {})
        self.launches = 0  # kernels launched so far (device backends count them; the bench reports them a step)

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

    def estimate(self) -> np.ndarray | None:
        """The weighted mean pose (x, y, theta; circular mean of theta) computed where the particles are, or None
        (the default) to have the scheduler download pose and log_weight and compute it on the host. Called only
        when this backend holds the newest pose and log_weight."""
        return None

    def device_nbytes(self, name: str, state: ParticleSet) -> int:
        """Bytes one move of field `name` carries (the scheduler counts them): the host copy's size unless the
        device stores it narrower (float32)."""
        return state.nbytes(name)

    def take_input_bytes(self) -> int:
        """Bytes of step inputs (controls, observations) sent and small results read back since the last call;
        the scheduler adds them to the block that just ran."""
        return 0

    def finish(self) -> None:
        """Wait until queued work is done (the scheduler calls this before it stops a block's clock)."""

    def close(self) -> None:
        """Release device resources."""
