# The built-in simulator seen through a monocular camera: 3-D point landmarks around the loop, observed as pixels
# (1 px noise) with known ids, inverse-depth landmarks in the filter (paper sections 2.4 and 2.6). The rendered
# camera world with FAST corners and ZSSD matching is source.kind: sim_camera.
seed: 1
source:
  kind: sim
  steps: 600
  dt: 0.1
  speed: 1.0
  loop: [30.0, 20.0]
  landmarks: 120
  margin: 8.0
motion:
  model: diff_drive
  track_width: 0.5
measurement:
  model: camera
  width: 640
  height_px: 480
  cu: 320
  cv: 240
  fku: 500
  fkv: 500
  sigma_px: 1.0
  height: 0.5
  pitch_deg: 0
  rho0: 0.1
  sigma_rho: 0.1
filter:
  particles: 256
  map_capacity: 160
  existence_miss: 0
