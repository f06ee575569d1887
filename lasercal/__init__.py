"""lasercal: one camera and one line laser as a calibrated 3-D obstacle sensor for mobile robots.

Every public name of every module is importable from here (``from lasercal import Camera``). The
names load their module on first use (PEP 562), so ``import lasercal`` stays light and the core
never drags in open3d, matplotlib or typer. The README's architecture section maps the modules.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# name -> module that defines it; generated from each module's __all__ and checked by
# tests/test_architecture.py, so it cannot drift. A function named like its module
# (triangulate, reconstruct) is left out: `lasercal.triangulate` must stay the module.
_EXPORTS: dict[str, str] = {
    # lasercal.errors
    "DegenerateGeometryError": "errors",
    "InputImageError": "errors",
    "LasercalError": "errors",
    "LasercalWarning": "errors",
    "PoseFileError": "errors",
    "RigFileError": "errors",
    "WorldFileError": "errors",
    # lasercal.camera
    "Camera": "camera",
    "DISTORTION_LENGTHS": "camera",
    # lasercal.laser_plane
    "LaserPlane": "laser_plane",
    # lasercal.frames
    "Mount": "frames",
    "T_world_robot": "frames",
    "apply_transform": "frames",
    "invert_transform": "frames",
    # lasercal.scene
    "Box": "scene",
    "Checkerboard": "scene",
    "Cylinder": "scene",
    "RobotSpec": "scene",
    "Target": "scene",
    "Wall": "scene",
    "World": "scene",
    # lasercal.rig
    "Rig": "rig",
    # lasercal.poses
    "HEADER": "poses",
    "Poses": "poses",
    "read_poses": "poses",
    "write_poses": "poses",
    # lasercal.atomic
    "atomic_path": "atomic",
    "atomic_write_bytes": "atomic",
    "atomic_write_text": "atomic",
    # lasercal.render_config
    "DEFAULT_RENDER": "render_config",
    "LaserSpec": "render_config",
    "RenderConfig": "render_config",
    "paper_camera": "render_config",
    "paper_laser": "render_config",
    "paper_mount": "render_config",
    # lasercal.render
    "RenderedView": "render",
    "Renderer": "render",
    "cast_rays": "render",
    "render_board_view": "render",
    "render_world_view": "render",
    "sensor_tilt_homography": "render",
    # lasercal.datasets
    "DatasetSpec": "datasets",
    "DatasetSummary": "datasets",
    "load_spec": "datasets",
    "load_truth": "datasets",
    "random_board_poses": "datasets",
    "render_dataset": "datasets",
    "robot_poses": "datasets",
    # lasercal.board
    "BoardConfig": "board",
    "BoardDetection": "board",
    "alternative_board_sizes": "board",
    "detect_board": "board",
    "to_gray": "board",
    # lasercal.intrinsics
    "IntrinsicsConfig": "intrinsics",
    "IntrinsicsResult": "intrinsics",
    "calibrate_intrinsics": "intrinsics",
    "observed_pixels": "intrinsics",
    "projection_difference": "intrinsics",
    # lasercal.calibration
    "CACHE_NAME": "calibration",
    "CalibrationRun": "calibration",
    "DetectedViews": "calibration",
    "detect_views": "calibration",
    "parse_board": "calibration",
    "run": "calibration",
    "write_report": "calibration",
    # lasercal.laser_calibration
    "BoardPose": "laser_calibration",
    "LaserCalibConfig": "laser_calibration",
    "LaserCalibration": "laser_calibration",
    "PlaneFit": "laser_calibration",
    "PlaneRefinement": "laser_calibration",
    "StripeImage": "laser_calibration",
    "StripeObservation": "laser_calibration",
    "StripePoints": "laser_calibration",
    "board_pose_from_corners": "laser_calibration",
    "calibrate_laser": "laser_calibration",
    "calibrate_laser_observations": "laser_calibration",
    "check_plane_geometry": "laser_calibration",
    "corners_clear_of_stripe": "laser_calibration",
    "fit_laser_plane": "laser_calibration",
    "leave_one_pose_out": "laser_calibration",
    "plane_params_cov": "laser_calibration",
    "refine_plane_image_space": "laser_calibration",
    "stripe_board_poses": "laser_calibration",
    "stripe_points_on_board": "laser_calibration",
    "stripe_points_on_board_plane": "laser_calibration",
    # lasercal.known_distance
    "KnownDistanceConfig": "known_distance",
    "KnownDistanceData": "known_distance",
    "KnownDistanceFit": "known_distance",
    "fit_known_distances": "known_distance",
    "load_known_distances": "known_distance",
    # lasercal.images
    "IMAGE_SUFFIXES": "images",
    "ImageItem": "images",
    "TWIN_CONVENTIONS": "images",
    "TwinPairs": "images",
    "VIDEO_SUFFIXES": "images",
    "expand_inputs": "images",
    "find_twin": "images",
    "iter_images": "images",
    "load_image": "images",
    "pair_twins": "images",
    # lasercal.stripe
    "StripeConfig": "stripe",
    "StripeDetection": "stripe",
    "StripeLine": "stripe",
    "detect_stripe": "stripe",
    "stripe_score": "stripe",
    # lasercal.triangulate
    "Triangulated": "triangulate",
    "Triangulator": "triangulate",
    "plane_region": "triangulate",
    # lasercal.localmap
    "FrameMap": "localmap",
    "LocalMapConfig": "localmap",
    "LocalMapper": "localmap",
    "Obstacle": "localmap",
    "frame_map": "localmap",
    "free_range": "localmap",
    # lasercal.occupancy
    "FREE": "occupancy",
    "OCCUPIED": "occupancy",
    "OccupancyConfig": "occupancy",
    "OccupancyGrid": "occupancy",
    "UNKNOWN": "occupancy",
    "occupancy_grid": "occupancy",
    "save_occupancy": "occupancy",
    # lasercal.nav.target
    "TargetConfig": "nav.target",
    "TargetDetection": "nav.target",
    "detect_target": "nav.target",
    # lasercal.nav.policy
    "Decision": "nav.policy",
    "NavDecision": "nav.policy",
    "PolicyConfig": "nav.policy",
    "PolicyState": "nav.policy",
    "decide": "nav.policy",
    "table1": "nav.policy",
    "wheel_command": "nav.policy",
    # lasercal.nav.control
    "ControlConfig": "nav.control",
    "WheelCommand": "nav.control",
    "saturate": "nav.control",
    "setpoint_command": "nav.control",
    "turn_command": "nav.control",
    # lasercal.nav.kinematics
    "DriveSpec": "nav.kinematics",
    "body_velocity": "nav.kinematics",
    "dead_reckon": "nav.kinematics",
    "integrate_pose": "nav.kinematics",
    # lasercal.nav.reference
    "DWAConfig": "nav.reference",
    "DWAResult": "nav.reference",
    "dwa_command": "nav.reference",
    "remember_points": "nav.reference",
    "scan_points": "nav.reference",
    # lasercal.nav.replay
    "ReplayFrame": "nav.replay",
    "ReplayResult": "nav.replay",
    "commands_csv": "nav.replay",
    "replay": "nav.replay",
    # lasercal.sim
    "SimConfig": "sim",
    "SimEvent": "sim",
    "SimResult": "sim",
    "collides": "sim",
    "default_rig": "sim",
    "events_jsonl": "sim",
    "random_world": "sim",
    "scaled_camera": "sim",
    "simulate": "sim",
    "summary": "sim",
    "trajectory_csv": "sim",
    # lasercal.simfiles
    "write_sim_outputs": "simfiles",
    # lasercal.rigfile
    "FORMAT_VERSION": "rigfile",
    "dumps": "rigfile",
    "export_opencv": "rigfile",
    "load": "rigfile",
    "loads": "rigfile",
    "save": "rigfile",
    "to_dict": "rigfile",
    # lasercal.worldfile
    "dump_world": "worldfile",
    "load_world": "worldfile",
    "loads_world": "worldfile",
    # lasercal.export
    "FusionConfig": "export",
    "fuse_points": "export",
    "read_points_ply": "export",
    "write_point_cloud": "export",
    "write_points_ply": "export",
    # lasercal.reconstruct
    "FrameInput": "reconstruct",
    "FramePipeline": "reconstruct",
    "FrameRecord": "reconstruct",
    "ReconstructConfig": "reconstruct",
    "Reconstruction": "reconstruct",
    "iter_frames": "reconstruct",
    "write_outputs": "reconstruct",
    # lasercal.demo
    "DemoResult": "demo",
    "bundled_data": "demo",
    "match_depth_errors": "demo",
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
