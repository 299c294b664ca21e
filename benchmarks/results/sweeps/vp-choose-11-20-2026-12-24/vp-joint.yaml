# configs/victoria_park.yaml with filter.association.joint=true
seed: 1
source:
  kind: victoria_park
  path: ${SLAMCORE_DATA}/victoria-park
  max_step_s: 1.0
  max_range: 30.0
motion:
  model: ackermann
  wheelbase: 2.83
  encoder_offset: 0.76
  noise_abs:
  - 0.5
  - 0.04
  noise_rel:
  - 0.05
  - 0.0
measurement:
  model: range_bearing
  sigma_range: 1.0
  sigma_bearing_deg: 4.0
  max_range: 30.0
  fov_deg: 180
  offset:
  - 3.78
  - 0.5
  - 0.0
filter:
  particles: 100
  map_capacity: 400
  existence_initial: 2
  existence_miss: 0
  association:
    method: ml
    new_landmark_p: 0.0005
    joint: true
  resampling:
    scheme: systematic
    threshold: 0.5
  weights: per_observation
backends:
  default: numpy
output:
  sinks:
    mcap:
      particles_every: 10
      landmarks_every: 50
