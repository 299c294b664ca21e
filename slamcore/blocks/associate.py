"""Data association: which map slot each observation belongs to, per particle.

Known ids: the slot whose lm_id equals the observation's id, else NEW. Maximum likelihood: for each
observation in turn, the slot maximising N(z - z_hat; 0, L_j), L_j = H_s R H_s^T + H_m Sigma_j H_m^T + Q
at pose_pred; if that likelihood is below p0 (filter.association.new_landmark_p), NEW. A slot takes at most
one observation per step. filter.association.order: best_first assigns the step's most likely (observation, slot)
pair first, then the next among the rest; joint: true re-decides the ambiguous observations by their joint
likelihood through the shared pose (docs/architecture.md, "Association under maximum likelihood"). With known ids and
filter.association.gate_chi2, a match whose squared Mahalanobis distance (with L) exceeds the gate becomes
GATED - slot: an outlier (a misread barcode), left out of FB2 and FB3's update.
"""

from slamcore.blocks.block import Block

ASSOCIATE = Block(
    "association",
    reads=("pose_pred", "pose_cov", "lm_mean", "lm_cov", "lm_anchor", "lm_desc", "lm_id"),
    writes=("assoc",),
    summary="per-particle data association (known ids or maximum likelihood with a new-landmark threshold)",
)
