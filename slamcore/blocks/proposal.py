"""FB2 proposal update (the FastSLAM 2.0 step).

Start from mu = pose_pred, Sigma = pose_cov. For each matched observation k (assoc >= 0), in order:
  z_hat = h(mu, mu_j); Q_j = Q + H_m Sigma_j H_m^T
  Sigma <- (H_s^T Q_j^-1 H_s + Sigma^-1)^-1;  mu <- mu + Sigma H_s^T Q_j^-1 (z - z_hat)
relinearising at the updated mu. Then pose ~ N(mu, Sigma) with normals (block FB2, draw 0).
A particle with no matched observation keeps FB1's sample. A singular Sigma (no motion) is regularised by 1e-9 I.
"""

from slamcore.blocks import Block

FB2 = Block(
    "FB2",
    reads=("pose", "pose_pred", "pose_cov", "lm_mean", "lm_cov", "lm_anchor", "assoc"),
    writes=("pose",),
    summary="fold matched observations into the pose Gaussian and sample the pose from it",
)
