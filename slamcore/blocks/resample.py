"""FB5 resampling.

Normalise log weights with log-sum-exp; N_eff = 1 / sum w^2 (paper eq. 6). When N_eff < threshold * M, draw
ancestors with the configured scheme (systematic: one uniform, particle 0; stratified, multinomial: one uniform
per particle; residual: floor(M w) copies, then multinomial on the remainder), copy every persistent field from
its ancestor and set log weights to -log M. Writes `ancestor`: the particle each one was copied from (its own
index when it did not resample). Returns {"neff": float, "resampled": bool}.
"""

from slamcore.blocks.block import Block
from slamcore.state import PERSISTENT

FB5 = Block(
    "FB5",
    reads=PERSISTENT,
    writes=(*PERSISTENT, "ancestor"),
    summary="normalise weights, N_eff, resample when below the threshold",
)
