# Intel Research Lab (Seattle; the Freiburg SLAM evaluation's raw CARMEN log): wall corners from the raw
# front laser (sensor.kind: laser, the corners extractor), unknown association, unicycle odometry from the log's
# poses. Check: python benchmarks/scan_map.py DIR draws the scans on the estimate (straight, single walls?)
seed: 1
source:
  kind: carmen
  path: ${SLAMCORE_DATA}/radish-raw/intel.clf.bz2
motion:
  model: unicycle
  noise_abs: [0.01, 0.005]     # as configs/aces.yaml: the outer rooms come out straighter than with
  noise_rel: [0.05, 0.05]      # [0.02, 0.03] and [0.1, 0.1] (docs/accuracy.md)
measurement:
  model: range_bearing
  sigma_range: 0.05
  sigma_bearing_deg: 1.0
  max_range: 15.0
  fov_deg: 180
sensor:
  kind: laser
  extractor: {kind: corners, max_return_m: 15.0, split_m: 0.1, min_points: 4, min_length_m: 0.25}
  max_range_m: 15.0
filter:
  particles: 100
  estimate_follow: true        # no jump: 1 m a step beyond the odometry at most (architecture.md "The continuous answer")
  map_capacity: 300
  existence_initial: 1
  existence_miss: 1
  association:
    method: ml
    new_landmark_p: 0.001
output:
  best_path: true              # score and draw the best particle's path (best_path.tum)
  sinks:
    mcap:
      particles_every: 20
      landmarks_every: 100
