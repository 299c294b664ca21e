"""The block interfaces: the paper's FB1..FB5 and data association, in the order a step runs them.

Each block declares the fields it reads and the fields it writes (`slamcore.state.SCHEMA` names). A block that
writes part of a field reads it too, so whoever runs it holds the whole current field first.
"""

from __future__ import annotations

from slamcore.blocks.associate import ASSOCIATE
from slamcore.blocks.block import Block, StepInputs
from slamcore.blocks.estimate import FB3
from slamcore.blocks.initialize import FB4
from slamcore.blocks.predict import FB1
from slamcore.blocks.proposal import FB2
from slamcore.blocks.resample import FB5

#: The blocks of one step, in order.
PIPELINE: tuple[Block, ...] = (FB1, ASSOCIATE, FB2, FB3, FB4, FB5)
BLOCKS: dict[str, Block] = {b.name: b for b in PIPELINE}
BLOCK_NAMES: tuple[str, ...] = tuple(BLOCKS)
#: the timing row of a step whose blocks went to their backend in one call (`slamcore.Backend.compute_step`)
ONE_CALL = "one_call"


def written_by(field: str) -> str:
    """The blocks that compute a field, as 'FB2/FB3' (FB5 only copies what the others wrote)."""
    return "/".join(b.name for b in PIPELINE if field in b.writes and b.name != "FB5")

__all__ = ["ASSOCIATE", "BLOCKS", "BLOCK_NAMES", "FB1", "FB2", "FB3", "FB4", "FB5", "ONE_CALL", "PIPELINE", "Block",
           "StepInputs", "written_by"]
