# The demo: FastSLAM 2.0 on the built-in simulated world (one lap of a 30 m x 20 m loop, 70 landmarks).
# Every key is optional; this file spells out the common ones. See docs/configuration.md for all of them.
seed: 1
source:
  kind: sim
  steps: 1000          # 100 s at 10 Hz, one lap
  dt: 0.1
  readings_per_step: 4
  landmarks: 70
motion:
  model: diff_drive
  track_width: 0.5
  noise_abs: [0.0005, 0.0005]   # m per wheel reading
  noise_rel: [0.05, 0.05]       # slip: std per metre travelled by the wheel
measurement:
  model: range_bearing
  sigma_range: 0.1
  sigma_bearing_deg: 1.0
  max_range: 12.0
  fov_deg: 180
filter:
  particles: 100
  map_capacity: 128
  association:
    method: known
  resampling:
    scheme: systematic
    threshold: 0.5
backends:
  default: numpy
