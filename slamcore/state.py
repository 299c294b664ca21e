"""The particle set: one schema of fields, allocated as a structure of arrays.

Every backend allocates its copies from `SCHEMA`; shapes are written in the symbols
M (particles), L (map capacity), D (landmark dimension), A (anchor dimension: 3 for the camera's inverse-depth
landmarks, 0 for point landmarks), E (descriptor dimension: 1 with a descriptor gate, else 0) and K (observations
this step).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Lifetime = Literal["persistent", "step"]


@dataclass(frozen=True)
class Field:
    """One array of the particle set."""

    name: str
    dtype: str  # "f" for a float field (float64 on the host, float32 on GPUs), "i32", "i64"
    shape: tuple[str | int, ...]
    lifetime: Lifetime
    doc: str

    def numpy_dtype(self, float_dtype: type = np.float64) -> np.dtype:
        return np.dtype(float_dtype if self.dtype == "f" else {"i32": np.int32, "i64": np.int64}[self.dtype])

    def resolve(self, dims: dict[str, int]) -> tuple[int, ...]:
        return tuple(dims[s] if isinstance(s, str) else s for s in self.shape)


SCHEMA: tuple[Field, ...] = (
    Field("pose", "f", ("M", 3), "persistent", "pose sample (x, y, theta)"),
    Field("pose_pred", "f", ("M", 3), "persistent", "noise-free prediction s_hat = g(s, u)"),
    Field("pose_cov", "f", ("M", 3, 3), "persistent", "motion noise R in pose space"),
    Field("log_weight", "f", ("M",), "persistent", "normalised log importance weight"),
    Field("lm_mean", "f", ("M", "L", "D"), "persistent", "landmark means"),
    Field("lm_cov", "f", ("M", "L", "D", "D"), "persistent", "landmark covariances (SPD)"),
    Field("lm_anchor", "f", ("M", "L", "A"), "persistent", "first-view camera position (camera; A = 0 otherwise)"),
    Field("lm_desc", "f", ("M", "L", "E"), "persistent", "descriptor at the first sighting (E = 1 with a "
          "descriptor gate, 0 otherwise)"),
    Field("lm_id", "i64", ("M", "L"), "persistent", "landmark id, -1 for a free slot"),
    Field("lm_exist", "i32", ("M", "L"), "persistent", "existence counter"),
    Field("lm_count", "i32", ("M",), "persistent", "occupied slots"),
    Field("assoc", "i32", ("M", "K"), "step", "slot of each observation; -1 new, -2 ignored, -3 - slot gated"),
    Field("ancestor", "i32", ("M",), "step", "the particle each one was copied from by FB5 this step (its own "
          "index when FB5 did not resample): the run follows these back for the best particle's path"),
)

FIELDS: dict[str, Field] = {f.name: f for f in SCHEMA}
PERSISTENT: tuple[str, ...] = tuple(f.name for f in SCHEMA if f.lifetime == "persistent")
STEP_FIELDS: tuple[str, ...] = tuple(f.name for f in SCHEMA if f.lifetime == "step")

FREE = -1  # lm_id of an empty slot
NEW = -1  # assoc: the observation starts a new landmark
IGNORED = -2  # assoc: the observation is not used this step
GATED = -3  # assoc <= GATED: the observation of slot GATED - assoc failed the gate (an outlier)
ID_STRIDE = 65536  # FB4 under unknown association numbers new landmarks step * ID_STRIDE + k


def set_bytes(particles: int, capacity: int, dim: int = 2, float_dtype: type = np.float64, anchor_dim: int = 0,
              desc_dim: int = 0) -> int:
    """The bytes of a particle set's persistent fields, before allocating it."""
    dims = {"M": particles, "L": capacity, "D": dim, "A": anchor_dim, "E": desc_dim, "K": 0}
    return sum(int(np.prod(f.resolve(dims), dtype=object)) * f.numpy_dtype(float_dtype).itemsize
               for f in SCHEMA if f.lifetime == "persistent")


class _Fields(dict):
    """A particle set's arrays by field name. A step field (`STEP_FIELDS`) is made when first asked for, for the
    set's current dims and filled with -2 (IGNORED), so that a step whose fields live on a device costs the host
    nothing (at 2^20 particles and 10 observations, making them every step took about 4 ms: host_costs.py)."""

    def __init__(self, owner: ParticleSet, arrays: dict[str, np.ndarray] | None = None):
        super().__init__(arrays or {})
        self.owner = owner

    def __missing__(self, name: str) -> np.ndarray:
        if name not in STEP_FIELDS:
            raise KeyError(name)
        f = FIELDS[name]
        a = self[name] = np.full(f.resolve(self.owner.dims), IGNORED, f.numpy_dtype(self.owner.float_dtype))
        return a


class ParticleSet:
    """The host copy of every field: `state["pose"]` is an (M, 3) float64 array. A set may be a shard of a larger
    one (`ParticleSet.view`): `first` is the global index of its first particle, which the reference kernels use
    for every particle's random numbers."""

    first: int = 0

    def __init__(self, particles: int, capacity: int, dim: int = 2, float_dtype: type = np.float64,
                 anchor_dim: int = 0, desc_dim: int = 0):
        self.dims = {"M": int(particles), "L": int(capacity), "D": int(dim), "A": int(anchor_dim),
                     "E": int(desc_dim), "K": 0}
        self.float_dtype = float_dtype
        self.arrays: dict[str, np.ndarray] = _Fields(self)  # the step fields made when asked for
        for f in SCHEMA:
            if f.lifetime == "persistent":
                self.arrays[f.name] = np.zeros(f.resolve(self.dims), f.numpy_dtype(float_dtype))
        self.arrays["lm_id"].fill(FREE)
        self.arrays["log_weight"].fill(-np.log(particles))

    @property
    def M(self) -> int:
        return self.dims["M"]

    @property
    def L(self) -> int:
        return self.dims["L"]

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]

    def __setitem__(self, name: str, value: np.ndarray) -> None:
        """Write into the existing array (its identity is kept; shared views stay valid)."""
        np.copyto(self.arrays[name], value, casting="same_kind")

    def begin_step(self, observations: int) -> None:
        """New step fields for this step's K observations (made, -2, when first asked for)."""
        self.dims["K"] = int(observations)
        for name in STEP_FIELDS:
            self.arrays.pop(name, None)

    def set_initial_pose(self, pose: np.ndarray) -> None:
        self.arrays["pose"][:] = pose
        self.arrays["pose_pred"][:] = pose

    @classmethod
    def view(cls, arrays: dict[str, np.ndarray], dims: dict[str, int], first: int = 0) -> ParticleSet:
        """A particle set over existing arrays (all with the same leading M = dims["M"]), without copying: a shard
        of particles first .. first + M - 1 of a larger set, as a multi-process backend's worker holds."""
        st = cls.__new__(cls)
        st.dims = dict(dims)
        st.float_dtype = next(a.dtype for n, a in arrays.items() if FIELDS[n].dtype == "f").type
        st.arrays = _Fields(st, arrays)
        st.first = int(first)
        return st

    @property
    def index(self) -> np.ndarray:
        """The global indices of the particles (uint32): the particle word of their random-number counters."""
        return np.arange(self.first, self.first + self.M, dtype=np.uint32)

    def copy(self) -> ParticleSet:
        other = ParticleSet.__new__(ParticleSet)
        other.first = self.first
        other.dims = dict(self.dims)
        other.float_dtype = self.float_dtype
        other.arrays = _Fields(other, {k: v.copy() for k, v in self.arrays.items()})
        return other

    def nbytes(self, name: str) -> int:
        return int(self.arrays[name].nbytes)
