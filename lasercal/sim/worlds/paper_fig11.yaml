# The paper's experiment (Fig. 11), world frame W in metres, z up; the robot starts at the
# origin facing +x (y to the left). Stage 1: turn left around another robot; stage 2: turn right
# around an office chair and pass between the two; stage 3: reach the target.
format_version: 1
floor: {albedo: 0.35}
robot: {start: [0.0, 0.0, 0.0], footprint_radius_m: 0.2, width_m: 0.40}
target: {position: [4.2, 0.3], radius: 0.08, height: 0.30, color: [0.05, 0.6, 0.1]}
cylinders:
  - {center: [1.5, -0.05], radius: 0.25, height: 0.6, albedo: 0.6}   # another robot
  - {center: [2.7, 1.0], radius: 0.3, height: 0.9, albedo: 0.5}      # office chair
