# UTIAS MRCLAM Dataset 6 (any of its five robots): known data association, unicycle odometry.
# Noise fitted once for all robots with benchmarks/fit_utias_noise.py (docs/accuracy.md says how).
seed: 1
source:
  kind: utias
  path: ${SLAMCORE_DATA}/utias-mrclam/MRCLAM_Dataset6
  robot: 1
  max_step_s: 0.5
motion:
  model: unicycle
  scale: [0.90, 0.89]          # the odometry overstates speed and turn rate by ~10% (fitted over all robots)
  noise_abs: [0.01, 0.02]      # std of (v [m/s], w [rad/s]) over a 1 s reading, left after calibration
  noise_rel: [0.1, 0.16]
measurement:
  model: range_bearing
  sigma_range: 0.15
  sigma_bearing_deg: 3.0       # inflated from the fitted 0.5 deg against particle depletion; 3 chosen on seeds 11-20 (docs/accuracy.md)
  max_range: 6.0
  fov_deg: 70
filter:
  particles: 100
  estimate_follow: true        # no jump: 1 m a step beyond the odometry at most (architecture.md "The continuous answer")
  map_capacity: 20
  existence_miss: 0            # the camera misses landmarks it faces; never remove them
  association:
    method: known
    gate_chi2: 100.0           # reject sightings beyond 10 sigma (wrong barcodes); better than 16 on seeds 11-20 (docs/accuracy.md)
  resampling:
    scheme: systematic
    threshold: 0.5
backends:
  default: numpy
output:
  sinks:
    mcap:
      particles_every: 5
