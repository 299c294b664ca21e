# Victoria Park from the raw laser scans: configs/victoria_park.yaml with a step per SICK scan and the trees found by
# slamcore's laser adapter (sensor.kind: laser, the trees extractor) instead of the pre-extracted detections.
seed: 1
source:
  kind: victoria_park
  path: ${SLAMCORE_DATA}/victoria-park
  observations: scans
  max_step_s: 1.0
  max_range: 30.0
motion:
  model: ackermann
  wheelbase: 2.83
  encoder_offset: 0.76
  noise_abs: [0.5, 0.04]
  noise_rel: [0.05, 0.0]
measurement:
  model: range_bearing
  sigma_range: 1.0
  sigma_bearing_deg: 4.0
  max_range: 30.0
  fov_deg: 180
  offset: [3.78, 0.50, 0.0]
sensor:
  kind: laser
  extractor: trees             # Guivant and Nebot's detector with its published thresholds
  max_range_m: 30.0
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
