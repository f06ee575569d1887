# calib_data/: the committed, rendered data set. Regenerate with
#   lasercal render calib_data/spec.yaml -o calib_data
# (deterministic: fixed seed; ~3 minutes on one core). Layout and truth format: docs/renderer.md.
# The rig is deliberately unlike any test's defaults: off-centre principal point, fx != fy,
# visible barrel distortion (k1 = -0.21) with some tangential terms, a 7 deg sheet 48 mm below
# the camera with 0.7 deg of roll, and a 0.05 px radial ripple that the camera model lacks.
format_version: 1
seed: 20261213
camera:
  width: 640
  height: 480
  fx: 575.0
  fy: 572.0
  cx: 327.2
  cy: 236.4
  dist: [-0.21, 0.06, 0.0006, -0.0004, 0.0]
  name: calib_data
laser:
  tilt_deg: 7.0
  baseline_m: 0.048
  roll_deg: 0.7
  fan_deg: 75.0
mount:
  height_m: 0.22
  x_m: 0.12
board:
  cols: 9
  rows: 6
  square_m: 0.025
  margin_m: 0.02
render: {ripple_px: 0.05}   # the committed defaults plus the ripple the camera model lacks
checkerboard:
  n_views: 20
  distance_m: [0.35, 0.7]
  max_tilt_deg: 35.0
  gray: true
stripes:
  n_poses: 10
  distance_m: [0.3, 0.6]
  max_tilt_deg: 25.0
sequence:
  n_frames: 30
  dt_s: 0.1
  speed_mps: 0.3
  turn_rate_deg_s: 3.0
  world:
    format_version: 1
    floor: {albedo: 0.35}
    robot: {start: [0.0, 0.0, 0.0], footprint_radius_m: 0.2, width_m: 0.40}
    target: {position: [3.2, 0.4], radius: 0.08, height: 0.30}
    cylinders:
      - {center: [1.4, -0.25], radius: 0.15, height: 0.6, albedo: 0.6}
      - {center: [2.3, 0.45], radius: 0.2, height: 0.45, albedo: 0.3}
    boxes:
      - {center: [1.8, 0.15], size: [0.3, 0.3, 0.4], yaw_deg: 20, albedo: 0.5}
      - {center: [2.6, -0.6], size: [0.5, 0.25, 0.25], yaw_deg: -10, albedo: 0.15}
    walls:
      - {start: [4.0, -3.0], end: [4.0, 3.0], height: 1.0, albedo: 0.7}
      - {start: [0.0, 1.6], end: [4.0, 1.6], height: 1.0, albedo: 0.55}
