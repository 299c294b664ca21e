"""FB1 prediction.

For each control reading u_r in order, per particle:
  pose      <- g(pose, u_r + n_r)      n_r ~ N(0, diag(std(u_r)^2)), normals from Philox (block FB1, draw r)
  pose_pred <- g(pose_pred, u_r)       the noise-free mean, starting from the previous pose sample
  pose_cov  <- G pose_cov G^T + W J M J^T W^T   (G = dg/ds, W = dg/d(ds, dth), J = d(ds, dth)/du)
with g the paper's eq. 2. pose_cov starts at zero each step.
"""

from slamcore.blocks.block import Block

FB1 = Block(
    "FB1",
    reads=("pose",),
    writes=("pose", "pose_pred", "pose_cov"),
    summary="sample each particle's pose from the motion model; propagate the mean and its covariance R",
)
