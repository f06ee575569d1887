"""Calibration: camera intrinsics from checkerboards and the laser plane from stripes.

``board`` finds the corners (``corner_refine`` centres each on the image's point symmetry),
``intrinsics`` solves the camera with its evidence (``board_warp``: an optional board bend;
``fisheye``: the equidistant lens; ``projection_uncertainty``: the map of a pixel's 1-sigma;
``compare``: the projection difference between two calibrations). The laser sheet
from stripes crossing board poses: ``stripe_points`` (board poses and 3-D stripe points),
``plane_fit`` (RANSAC and total least squares), ``plane_refine`` (the image-space refinement),
``plane_uncertainty`` (covariance, leave-one-pose-out, the intrinsics' share) and ``laser`` (the
pipeline from images to a ``LaserCalibration``). ``known_distance``
fits the sheet from hand-measured distances (hobby rigs without a board; ``distance_manifest``
reads their CSV), and ``pipeline`` is ``lasercal calibrate``: all of it from folders of images
to one rig and a report.
"""
