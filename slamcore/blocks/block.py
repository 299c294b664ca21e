"""A block's declaration and a step's inputs: what every block module and the scheduler share."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Block:
    """A functional block: its name, the fields it reads and writes, and a one-line summary."""

    name: str
    reads: tuple[str, ...]
    writes: tuple[str, ...]
    summary: str


@dataclass
class StepInputs:
    """What one time step brings: the control readings since the last step and the observations.

    controls: (n, 3) rows (u1, u2, dt) of the motion model, applied in order (n may be 0).
    z: (K, D) observations (range, bearing for the laser). ids: (K,) known landmark ids, or None.
    desc: (K,) a descriptor per observation (a trunk's diameter), or None; with filter.association.descriptor_gate
    it gates association and FB4 stores it with the landmark.
    """

    step: int
    t: float
    controls: np.ndarray
    z: np.ndarray
    ids: np.ndarray | None = None
    desc: np.ndarray | None = None

    @property
    def K(self) -> int:
        return int(self.z.shape[0])
