"""Navigation: target detection, the Table 1 policy, the controllers, kinematics, replay.

The downstream stage of the paper (Sec 3 and 5): from a frame's local map
(:class:`lasercal.localmap.FrameMap`) and the target marker to wheel speeds.
:func:`replay` runs it over a recorded sequence of laser images (``lasercal navigate``).
"""

from __future__ import annotations

from lasercal.nav.control import (
    ControlConfig,
    WheelCommand,
    saturate,
    setpoint_command,
    turn_command,
)
from lasercal.nav.kinematics import DriveSpec, body_velocity, dead_reckon, integrate_pose
from lasercal.nav.policy import (
    Decision,
    NavDecision,
    PolicyConfig,
    PolicyState,
    decide,
    table1,
    wheel_command,
)
from lasercal.nav.reference import DWAConfig, DWAResult, dwa_command, scan_points
from lasercal.nav.replay import ReplayFrame, ReplayResult, commands_csv, replay
from lasercal.nav.target import TargetConfig, TargetDetection, detect_target

__all__ = [
    "ControlConfig",
    "DWAConfig",
    "DWAResult",
    "Decision",
    "DriveSpec",
    "NavDecision",
    "PolicyConfig",
    "PolicyState",
    "ReplayFrame",
    "ReplayResult",
    "TargetConfig",
    "TargetDetection",
    "WheelCommand",
    "body_velocity",
    "commands_csv",
    "dead_reckon",
    "decide",
    "detect_target",
    "dwa_command",
    "integrate_pose",
    "replay",
    "saturate",
    "scan_points",
    "setpoint_command",
    "table1",
    "turn_command",
    "wheel_command",
]
