# configs/victoria_park.yaml with motion.scale=[0.9962,1.0586] motion.steering_offset=0.0046 motion.noise_abs=[0.11,0.041] motion.noise_rel=[0.012,0.0] measurement.sigma_range=0.6 measurement.sigma_bearing_deg=2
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
  - 0.11
  - 0.041
  noise_rel:
  - 0.012
  - 0.0
  scale:
  - 0.9962
  - 1.0586
  steering_offset: 0.0046
measurement:
  model: range_bearing
  sigma_range: 0.6
  sigma_bearing_deg: 2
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
