"""FB2 proposal update (the FastSLAM 2.0 step).

Start from mu = pose_pred, Sigma = pose_cov. For each matched observation k (assoc >= 0), in order:
  z_hat = h(mu, mu_j); Q_j = Q + H_m Sigma_j H_m^T
  Sigma <- (H_s^T Q_j^-1 H_s + Sigma^-1)^-1;  mu <- mu + Sigma H_s^T Q_j^-1 (z - z_hat)
relinearising at the updated mu. Under filter.weights: joint each adds its predictive log-density under the
Gaussian folded so far,
  S = H_s Sigma H_s^T + Q_j;  log_weight += -1/2 nu^T S^-1 nu - 1/2 log det(2 pi S)
(the step's importance weight p(z_1..K | s_{t-1}, map) in sequence: docs/architecture.md, "The importance weight").
Then pose ~ N(mu, Sigma) with normals (block FB2, draw 0).
A particle with no matched observation keeps FB1's sample. A singular Sigma (no motion) is regularised by 1e-9 I.
"""

from slamcore.blocks.block import Block

FB2 = Block(
    "FB2",
    reads=("pose", "pose_pred", "pose_cov", "lm_mean", "lm_cov", "lm_anchor", "assoc", "log_weight"),
    writes=("pose", "log_weight"),
    summary="fold matched observations into the pose Gaussian, weigh them in sequence, and sample the pose",
)
