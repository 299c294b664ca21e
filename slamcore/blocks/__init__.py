"""The block interfaces: the paper's FB1..FB5 and data association, in the order a step runs them.

Each block declares the fields it reads and the fields it writes (`slamcore.state.SCHEMA` names). A block that
writes part of a field reads it too, so whoever runs it holds the whole current field first.
"""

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


from slamcore.blocks.associate import ASSOCIATE  # noqa: E402
from slamcore.blocks.estimate import FB3  # noqa: E402
from slamcore.blocks.initialize import FB4  # noqa: E402
from slamcore.blocks.predict import FB1  # noqa: E402
from slamcore.blocks.proposal import FB2  # noqa: E402
from slamcore.blocks.resample import FB5  # noqa: E402

#: The blocks of one step, in order.
PIPELINE: tuple[Block, ...] = (FB1, ASSOCIATE, FB2, FB3, FB4, FB5)
BLOCKS: dict[str, Block] = {b.name: b for b in PIPELINE}
BLOCK_NAMES: tuple[str, ...] = tuple(BLOCKS)

__all__ = ["ASSOCIATE", "BLOCKS", "BLOCK_NAMES", "FB1", "FB2", "FB3", "FB4", "FB5", "PIPELINE", "Block", "StepInputs"]
