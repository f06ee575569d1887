format_version: 1
image_width: 640
image_height: 480
camera_name: calib_data
camera_matrix:
  rows: 3
  cols: 3
  data: [575.0, 0.0, 327.2, 0.0, 572.0, 236.4, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.21, 0.06, 0.0006, -0.0004, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [575.0, 0.0, 327.2, 0.0, 0.0, 572.0, 236.4, 0.0, 0.0, 0.0, 1.0, 0.0]
mount: {height_m: 0.22, x_m: 0.12, y_m: 0.0, pitch_deg: 0.0}
laser_plane:
  normal: [0.01221700083524717, -0.992472077585008, 0.12186024825466867]
  offset_m: -0.047638659724080386
  tilt_deg: 7.0
  baseline_m: 0.048
  roll_deg: 0.7000000000000001
provenance: {tool: lasercal 0.1.0 render (ground truth), seed: 20261213, note: 'true rig of a rendered
    data set; the images also carry a radial ripple of 0.05 px (period 0.12) and a sensor tilt of [0.0,
    0.0] deg that this camera model cannot represent'}
