"""FB4 landmark initialization.

Each NEW observation starts a landmark in the lowest free slot, from the sampled pose:
  mu = inverse(pose, z), Sigma = G Q G^T, lm_id = the observation's id (known ids) or step * 65536 + k,
  lm_exist = filter.existence_initial.
With no free slot, `filter.map_full` decides: `drop_least_seen` overwrites the slot with the lowest existence
counter (lowest slot on ties), `error` stops the run.
"""

from slamcore.blocks.block import Block

FB4 = Block(
    "FB4",
    reads=("pose", "lm_mean", "lm_cov", "lm_anchor", "lm_desc", "lm_id", "lm_exist", "lm_count", "assoc"),
    writes=("lm_mean", "lm_cov", "lm_anchor", "lm_desc", "lm_id", "lm_exist", "lm_count"),
    summary="initialise new landmarks from the sampled pose",
)
