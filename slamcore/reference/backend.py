"""The `numpy` reference backend: every block in float64, vectorized over particles; the oracle."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from slamcore.backend import Availability, Backend, FilterSpec
from slamcore.blocks import BLOCK_NAMES, StepInputs
from slamcore.models import RangeBearing
from slamcore.reference import associate, estimate, generic, initialize, predict, proposal, resample

KERNELS = {
    "FB1": predict.run,
    "association": associate.run,
    "FB2": proposal.run,
    "FB3": estimate.run,
    "FB4": initialize.run,
    "FB5": resample.run,
}
# models other than 2-D range-bearing (the camera) run these blocks on batched matrices
GENERIC = {**KERNELS, "association": generic.associate, "FB2": generic.proposal, "FB3": generic.estimate}



def kernel(spec, block: str) -> Callable:
    """The reference's function for `block` under this run's measurement model: `f(spec, state, inputs) -> dict`,
    on every particle of `state` (a whole set or a `ParticleSet.view` shard). FB5 needs the whole set."""
    return (KERNELS if isinstance(spec.measurement, RangeBearing) else GENERIC)[block]


class NumpyBackend(Backend):
    """Reference backend (float64, host-resident)."""

    name = "numpy"
    blocks = frozenset(BLOCK_NAMES)
    host_resident = True
    description = "reference: float64 numpy, vectorized over particles"

    @classmethod
    def availability(cls) -> Availability:
        return Availability(True, f"numpy {np.__version__}")

    def refuses(self, block: str, spec: FilterSpec) -> str | None:
        return associate.refusal(block, spec)

    def upload(self, name: str, array: np.ndarray) -> None:
        self.state[name] = array

    def download(self, name: str) -> np.ndarray:
        return self.state[name]

    def compute(self, block: str, inputs: StepInputs) -> dict[str, Any]:
        return kernel(self.spec, block)(self.spec, self.state, inputs)
