"""Files: the rig and world YAML, pose CSV, point clouds, and atomic writes.

The edges where lasercal meets the disk: ``yaml_reader`` (the one bounded, alias-free way every
YAML file is read), ``rigfile`` and ``worldfile`` (YAML with errors naming key and line),
``poses`` (CSV), ``pointcloud`` (open3d fusion, PLY and PCD) and ``atomic`` (every output
written to a temporary file, then renamed).
"""
