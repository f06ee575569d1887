"""lasercal: one camera and one line laser as a calibrated 3-D obstacle sensor for mobile robots.

The names a notebook needs are importable from here (``from lasercal import Camera``); everything
else lives in its module (``lasercal.sensing.localmap.free_range``). The names load their module on
first use (PEP 562), so ``import lasercal`` stays light and the core never drags in open3d,
matplotlib or typer. The README's architecture section maps the packages:

- the geometry core: ``camera``, ``laser_plane``, ``frames``, ``rig``, ``scene``, ``errors``;
- ``calib``: checkerboard corners, intrinsics, the laser plane, the ``calibrate`` pipeline;
- ``sensing``: images, stripe detection, triangulation, local map, occupancy, the frame pipeline;
- ``nav``: target, Table 1, memory and detour composed into the policy, control, kinematics,
  the reference planner, replay;
- ``sim``: the renderer, data sets, worlds, the closed loop and its sensors;
- ``io``: rig, world and pose files, point clouds, atomic writes;
- ``plots`` and ``cli``: the edges.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# name -> module that defines it (or the package that re-exports it); each name is in that
# module's __all__, which tests/test_architecture.py checks.
_EXPORTS: dict[str, str] = {
    # errors
    "DegenerateGeometryError": "errors",
    "InputImageError": "errors",
    "LasercalError": "errors",
    "LasercalWarning": "errors",
    "RigFileError": "errors",
    # the geometry core
    "Camera": "camera",
    "LaserPlane": "laser_plane",
    "Mount": "frames",
    "T_world_robot": "frames",
    "apply_transform": "frames",
    "invert_transform": "frames",
    "Rig": "rig",
    "Checkerboard": "scene",
    "World": "scene",
    # files
    "load_rig": "io.rigfile",
    "save_rig": "io.rigfile",
    "load_world": "io.worldfile",
    "Poses": "io.poses",
    "read_poses": "io.poses",
    # calibration
    "detect_board": "calib.board",
    "calibrate_intrinsics": "calib.intrinsics",
    "IntrinsicsResult": "calib.intrinsics",
    "calibrate_laser": "calib.laser",
    "LaserCalibration": "calib.laser",
    "fit_known_distances": "calib.known_distance",
    "run_calibration": "calib.pipeline",
    # sensing
    "iter_images": "sensing.images",
    "load_image": "sensing.images",
    "StripeConfig": "sensing.stripe",
    "detect_stripe": "sensing.stripe",
    "Triangulator": "sensing.triangulate",
    "LocalMapper": "sensing.localmap",
    "FrameMap": "sensing.localmap",
    "FramePipeline": "sensing.pipeline",
    "reconstruct": "sensing.reconstruct",
    "occupancy_grid": "sensing.occupancy",
    # navigation
    "detect_target": "nav.target",
    "PolicyConfig": "nav.policy",
    "decide": "nav.policy",
    # simulation
    "Renderer": "sim.render",
    "render_dataset": "sim.datasets",
    "SimConfig": "sim.loop",
    "simulate": "sim.loop",
    "random_world": "sim.random_worlds",
    "run_demo": "demo",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'lasercal' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"lasercal.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
