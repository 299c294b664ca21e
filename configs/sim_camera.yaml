# The rendered camera world: a textured room around a 20 m x 10 m loop (about 57 m a lap), a wheeled robot with
# wheel encoders (the paper's eq. 2, 4-5) and a forward camera at 640x480, 10 frames a second. The camera adapter
# finds FAST corners, matches them by ZSSD inside the best particle's predictions, and starts inverse-depth landmarks.
seed: 1
source:
  kind: sim_camera
  steps: 600
  dt: 0.1
  speed: 1.0
  loop: [20.0, 10.0]
  corner_radius: 2.0
motion:
  model: diff_drive
  track_width: 0.5
measurement:
  model: camera
  width: 640
  height_px: 480
  cu: 319.5
  cv: 239.5
  fku: 450
  fkv: 450
  sigma_px: 1.0
  height: 0.6
  rho0: 0.15
  sigma_rho: 0.4               # a weak depth prior: 0.15 mapped worse (docs/accuracy.md)
sensor:
  kind: camera
  max_corners: 400
  new_per_image: 8             # fewer, longer-lived landmarks: 15 a frame churned the map (docs/accuracy.md)
filter:
  particles: 256
  map_capacity: 400
  existence_initial: 1
  existence_miss: 1
output:
  sinks:
    mcap:
      particles_every: 5
