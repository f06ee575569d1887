format_version: 1
floor: {albedo: 0.35}
robot:
  start: [0.0, 0.0, 0.0]
  footprint_radius_m: 0.2
  width_m: 0.4
target:
  position: [3.2, 0.4]
  radius: 0.08
  height: 0.3
  color: [0.05, 0.6, 0.1]
cylinders:
- center: [1.4, -0.25]
  radius: 0.15
  height: 0.6
  albedo: 0.6
- center: [2.3, 0.45]
  radius: 0.2
  height: 0.45
  albedo: 0.3
boxes:
- center: [1.8, 0.15]
  size: [0.3, 0.3, 0.4]
  yaw_deg: 20.0
  albedo: 0.5
- center: [2.6, -0.6]
  size: [0.5, 0.25, 0.25]
  yaw_deg: -10.0
  albedo: 0.15
walls:
- start: [4.0, -3.0]
  end: [4.0, 3.0]
  height: 1.0
  albedo: 0.7
- start: [0.0, 1.6]
  end: [4.0, 1.6]
  height: 1.0
  albedo: 0.55
