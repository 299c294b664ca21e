seed: 1
steps: null
source:
  kind: victoria_park
  path: /work/main/.gpudata/datasets/victoria-park
  max_step_s: 1.0
  max_range: 30.0
sensor:
  kind: none
motion:
  noise_abs:
  - 0.5
  - 0.04
  noise_rel:
  - 0.05
  - 0.0
  scale:
  - 1.0
  - 1.0
  model: ackermann
  wheelbase: 2.83
  encoder_offset: 0.76
  steering_offset: 0.0
measurement:
  model: range_bearing
  sigma_range: 1.0
  sigma_bearing_deg: 4.0
  max_range: 30.0
  min_range: 0.0
  fov_deg: 180.0
  offset:
  - 3.78
  - 0.5
  - 0.0
filter:
  particles: 4096
  map_capacity: 400
  map_full: drop_least_seen
  existence_initial: 2
  existence_miss: 0
  association:
    method: ml
    new_landmark_p: 0.0005
    gate_chi2: null
    descriptor_gate: null
    order: sequential
    joint: false
  resampling:
    scheme: systematic
    threshold: 0.5
  weights: per_observation
  estimate: cluster
  estimate_link_m: 2.0
  estimate_follow: true
  estimate_follow_m: 1.0
  estimate_follow_deg: 10.0
backends:
  default: opencl
  FB1: null
  association: null
  FB2: null
  FB3: null
  FB4: null
  FB5: null
  options: {}
  sync: step
  chunk: 32
output:
  best_path: false
  sinks:
    mcap:
      particles_every: 10
      landmarks_every: 50
