"""Calibration: camera intrinsics from checkerboards and the laser plane from stripes.

``board`` finds the corners, ``intrinsics`` solves the camera with its evidence. The laser sheet
from stripes crossing board poses: ``stripe_points`` (board poses and 3-D stripe points),
``plane_fit`` (RANSAC and total least squares), ``plane_refine`` (the image-space refinement),
``plane_uncertainty`` (covariance, leave-one-pose-out, the intrinsics' share) and ``laser`` (the
pipeline from images to a ``LaserCalibration``). ``known_distance`` fits the sheet from
hand-measured distances (hobby rigs without a board), and ``pipeline`` is ``lasercal calibrate``:
all of it from folders of images to one rig and a report.
"""
