# KITTI odometry sequence 06, frames 0-50 (about 60 m): the left grey camera through the camera adapter,
# inverse-depth landmarks, and made-up odometry (true motion with 3% scale noise and 0.5 deg of turn noise a frame:
# KITTI has no wheel odometry; slamcore.sources.kitti says how it is made).
seed: 1
source:
  kind: kitti
  path: ${SLAMCORE_DATA}/kitti-odometry-snippets/seq06_frames000-050
  scale_error: 0.0
  scale_noise: 0.03
  heading_noise_deg: 0.5
motion:
  model: unicycle
  noise_abs: [0.05, 0.03]      # std of (v [m/s], w [rad/s]) over 1 s: 0.5 deg a frame at 10 Hz is 0.028 rad/s
  noise_rel: [0.01, 0.0]       # 3% a frame at 10 Hz is ~0.95% of v over 1 s
measurement:
  model: camera               # intrinsics from calib.txt's P0, image size from the frames (slamcore.sources.kitti)
  sigma_px: 2.0               # with filter.weights below: chosen on seeds 11-20 (docs/accuracy.md, 2026-12-24)
  height: 1.65
  rho0: 0.05
  sigma_rho: 0.05
  min_depth: 2.0
sensor:
  kind: camera
  max_corners: 500
  grid: [12, 4]
  new_per_image: 15           # chosen on seeds 4-9 (benchmarks/results/kitti-new-per-image-2026-12-15.txt)
  max_search_px: 60
  max_zssd: 800                # real frames change more between views than the rendered ones (300)
filter:
  particles: 256
  estimate_follow: true        # no jump: 1 m a step beyond the odometry at most (architecture.md "The continuous answer")
  map_capacity: 600
  existence_miss: 1
  weights: per_observation    # the joint default (727d8a1) took seq 06 from 0.314 to 0.540 m (docs/accuracy.md)
output:
  sinks:
    mcap:
      particles_every: 5
