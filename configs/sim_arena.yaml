# The built-in simulator shaped like the UTIAS arena: 15 landmarks around an 8 m x 4 m loop, a slow unicycle robot,
# and a narrow camera-like range-bearing sensor, with configs/utias.yaml's fitted noise (and the fitted 0.5 deg
# bearing noise). The filter's models match the data exactly here; docs/accuracy.md compares it with real data.
seed: 1
source:
  kind: sim
  steps: 4500          # 900 s at 5 Hz
  dt: 0.2
  readings_per_step: 4
  speed: 0.2
  loop: [8.0, 4.0]
  corner_radius: 1.5
  landmarks: 15
  margin: 2.0
  min_separation: 0.5
motion:
  model: unicycle
  noise_abs: [0.01, 0.02]
  noise_rel: [0.1, 0.16]
measurement:
  model: range_bearing
  sigma_range: 0.15
  sigma_bearing_deg: 0.5
  max_range: 6.0
  fov_deg: 70
filter:
  particles: 100
  map_capacity: 20
