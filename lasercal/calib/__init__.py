"""Calibration: camera intrinsics from checkerboards and the laser plane from stripes.

``board`` finds the corners, ``intrinsics`` solves the camera with its evidence, ``laser`` fits
the laser sheet from stripes crossing board poses, ``known_distance`` fits it from hand-measured
distances (hobby rigs without a board), and ``pipeline`` is ``lasercal calibrate``: all of it
from folders of images to one rig and a report.
"""
