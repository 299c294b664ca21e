# Victoria Park: unknown data association, Ackermann model with the ACFR vehicle geometry, trees as landmarks.
seed: 1
source:
  kind: victoria_park
  path: ${SLAMCORE_DATA}/victoria-park
  max_step_s: 1.0
  max_range: 30.0
motion:
  model: ackermann
  wheelbase: 2.83          # L [m]
  encoder_offset: 0.76     # H [m], the rear-left wheel's encoder from the centre line
  noise_abs: [0.5, 0.04]   # std of (speed [m/s], steering [rad]) over a 1 s reading
  noise_rel: [0.05, 0.0]
measurement:
  model: range_bearing
  sigma_range: 1.0
  sigma_bearing_deg: 4.0
  max_range: 30.0
  fov_deg: 180
  offset: [3.78, 0.50, 0.0]  # laser a ahead of the rear axle, b to the left
filter:
  particles: 100
  estimate_follow: true        # no jump: 1 m a step beyond the odometry at most (architecture.md "The continuous answer")
  map_capacity: 400
  existence_initial: 2
  existence_miss: 0            # trees hide each other: a tree in range but not detected is no evidence against it
  association:
    method: ml
    new_landmark_p: 0.0005
  resampling:
    scheme: systematic
    threshold: 0.5
  weights: per_observation     # joint was no better beyond the spread on seeds 11-20 and worse on 1-10 (docs/accuracy.md)
backends:
  default: numpy
output:
  sinks:
    mcap:
      particles_every: 10
      landmarks_every: 50
