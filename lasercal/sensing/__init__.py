"""Sensing: from camera frames to 3-D points, local maps and an occupancy grid.

``images`` reads frames (files, folders, globs, videos, laser-on/off twins), ``stripe`` finds the
laser stripe, ``triangulate`` turns its centres into points with their depth uncertainty,
``localmap`` reduces a frame's points to obstacles and a per-column scan, ``occupancy`` fuses
scans into a 2-D grid, ``pipeline`` is the one per-frame path every command shares, and
``reconstruct`` runs it over a whole sequence (``lasercal reconstruct``); ``detect_run`` finds
the stripe without a rig (``lasercal detect``), and ``image_header`` checks an image's size
before it is decoded.
"""
