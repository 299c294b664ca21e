"""FB3 estimation: EKF update of matched landmarks, importance weights, existence.

For each matched observation k of slot j, at the sampled pose:
  S = H_m Sigma_j H_m^T + Q; K = Sigma_j H_m^T S^-1
  mu_j <- mu_j + K (z - z_hat); Sigma_j <- (I - K H_m) Sigma_j (I - K H_m)^T + K Q K^T   (Joseph form)
Weight: under filter.weights: per_observation each match adds its log-likelihood at pose_pred with L (below);
under joint FB2 weighed the matches. Under maximum-likelihood association, log_weight += log p0 for each NEW
observation; an observation the gate rejected (assoc = GATED - slot) adds the log-likelihood of one on the gate,
-gate/2 - 1/2 log det(2 pi L); L = H_s R H_s^T + H_m Sigma_j H_m^T + Q at pose_pred.
Existence: matched slots +1; occupied slots predicted in view (range, field of view), not matched and not gated
lose filter.existence_miss;
a slot whose counter drops below 0 is freed (lm_id = -1, lm_count - 1).
"""

from slamcore.blocks.block import Block

FB3 = Block(
    "FB3",
    reads=("pose", "pose_pred", "pose_cov", "lm_mean", "lm_cov", "lm_anchor", "lm_id", "lm_exist", "lm_count",
           "assoc", "log_weight"),
    writes=("lm_mean", "lm_cov", "lm_id", "lm_exist", "lm_count", "log_weight"),
    summary="EKF update of every matched landmark; importance weight of each particle; existence counting",
)
