"""Closed-loop simulation: render what the robot's camera sees, run the pipeline, drive the robot.

Each step at ``rate_hz`` (30 Hz, the paper's rate): the renderer (:mod:`lasercal.sim.render`, fast
mode) draws the camera's view with the laser on; the pipeline of ``lasercal reconstruct``
(:class:`lasercal.sensing.pipeline.FramePipeline`: stripe, triangulation, local map) turns it
into obstacles and a scan, :func:`lasercal.nav.target.detect_target` finds the marker;
the planner (one of :data:`PLANNERS`: Table 1, :mod:`lasercal.nav.policy`; DWA under a global
planner, :mod:`lasercal.nav.dwa`; or DWA alone, :mod:`lasercal.nav.reference`) sets the wheel
speeds; exact differential-drive kinematics
(:mod:`lasercal.nav.kinematics`) move the robot. The planner sees only odometry (the commanded
wheel speeds integrated, optionally with wheel slip in the true motion), never the true pose.

``sensor="truth"`` replaces render + stripe detection by an exact ray cast of the laser sheet
(:mod:`lasercal.sim.sensors`): the same FrameMap path, for quick runs and tests.

Collisions are checked every step on the robot's body (its rectangle when ``RobotSpec.length_m``
is given, else the circle of ``RobotSpec.footprint_radius_m``) against cylinders, boxes, walls
and the target post. A run ends
with ``reached`` (true distance to the target within ``d_s + reach_tolerance_m``),
``collision``, ``stopped_short`` (the policy declared arrival elsewhere) or ``timeout``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal, get_args

import numpy as np
from numpy.typing import NDArray

from lasercal.camera import Camera
from lasercal.errors import ConfigError
from lasercal.frames import (
    Mount,
    robot_to_world_xy,
    world_to_robot_xy,
)
from lasercal.laser_plane import LaserPlane
from lasercal.nav.control import ControlConfig, WheelCommand
from lasercal.nav.dwa import DWAPlannerConfig, DWAPlannerState, dwa_planner_step
from lasercal.nav.kinematics import DriveSpec, integrate_pose
from lasercal.nav.policy import Decision, PolicyConfig, PolicyState, decide, wheel_command
from lasercal.nav.reference import DWAConfig, dwa_command, remember_points
from lasercal.nav.target import TargetConfig
from lasercal.rig import Rig
from lasercal.scene import RobotSpec, World
from lasercal.sim.collision import FootprintChecker, footprint_collides
from lasercal.sim.render.config import RenderConfig
from lasercal.sim.sensors import PipelineSensor, SensorReading, TruthSensor

__all__ = ["PLANNERS", "PlannerName", "SimConfig", "SimEvent", "SimResult", "default_sim_rig",
           "for_robot", "scaled_camera", "simulate"]

PlannerName = Literal["table1", "dwa", "dwa-local"]
#: The planners :class:`SimConfig` accepts (``lasercal evaluate --planner`` lists these), on the
#: same sensor, robot and time limit and the same obstacle memory but for its horizon and reach
#: (:mod:`lasercal.nav.dwa`): ``table1``, the paper's policy
#: (:func:`lasercal.nav.policy.decide`); ``dwa``, DWA under a global planner with recovery, as
#: ROS's move_base (:func:`lasercal.nav.dwa.dwa_planner_step`); ``dwa-local``, DWA alone with its
#: own obstacle memory (:func:`lasercal.nav.reference.dwa_command`).
PLANNERS: tuple[str, ...] = get_args(PlannerName)


@dataclass(frozen=True)
class SimConfig:
    """How a simulation runs.

    Parameters
    ----------
    rate_hz : float
        Frames (and control steps) per simulated second.
    time_limit_s : float
        Simulated time after which the run ends with ``timeout``.
    planner : {"table1", "dwa", "dwa-local"}
        One of :data:`PLANNERS`, all on the same FrameMap.
    sensor : {"pipeline", "truth"}
        Full image pipeline, or the exact laser ray cast (module docstring).
    frame_scale : float
        Scale of the rig's camera (0.5, the default, renders 320x240 for a 640x480 rig: three
        times faster, and enough for the stripe; at 0.25 it aliases away); intrinsics scale.
    render : RenderConfig or None
        None: ``DEFAULT_RENDER.fast()``.
    stripe_preset : str
        :meth:`lasercal.sensing.stripe.StripeConfig.preset` name.
    laser_power : float
        :attr:`lasercal.sim.render.config.LaserSpec.power` of the simulated projector. The
        renderer's
        default (2.5, for calibration boards at 0.5 m) leaves the floor stripe 2 m ahead on a
        0.35-albedo floor undetectable; a navigation laser must return the floor at the free
        range (``docs/paper-errata.md``), and 60 does at 320x240 (318 of 320 columns for the
        default rig).
    laser_fan_deg : float
        Full fan angle of the simulated projector's sheet, degrees
        (:attr:`lasercal.sim.render.config.LaserSpec.fan_deg`): a camera wider than the fan
        sees the stripe only within it.
    policy, control, drive, dwa, target : configs
        Of the policy, the controllers, the robot, ``dwa-local`` and the marker detector.
    dwa_planner : DWAPlannerConfig
        Of ``dwa``: its local DWA, global planner and recovery. Its memory (but for
        ``frames``, ``travel_m`` and ``seen_within_m``), robot width, target exclusion and
        missing-stripe rule are replaced by the policy's (the same map, robot and reading of
        the stripe as Table 1), its DWA's period and ``d_s`` by ``rate_hz`` and the policy's,
        as for ``dwa-local``, and its DWA's ``robot_radius_m`` by ``dwa.robot_radius_m`` (one
        footprint for both DWAs).
    wheel_slip : float
        Relative standard deviation of each wheel's true speed about the command (odometry drift).
    reach_tolerance_m : float
        ``reached`` when the true distance to the target is within ``d_s + reach_tolerance_m``.
    keep_frames : int
        Keep every ``keep_frames``-th rendered image in the result (0: none).
    rng : int or None
        Seed of the render noise and the wheel slip.
    """

    rate_hz: float = 30.0
    time_limit_s: float = 60.0
    planner: PlannerName = "table1"
    sensor: Literal["pipeline", "truth"] = "pipeline"
    frame_scale: float = 0.5
    render: RenderConfig | None = None
    stripe_preset: str = "fast"
    laser_power: float = 60.0
    laser_fan_deg: float = 70.0
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    drive: DriveSpec = field(default_factory=DriveSpec)
    dwa: DWAConfig = field(default_factory=DWAConfig)
    dwa_planner: DWAPlannerConfig = field(default_factory=DWAPlannerConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    wheel_slip: float = 0.0
    reach_tolerance_m: float = 0.15
    keep_frames: int = 0
    rng: int | None = 0

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ConfigError(f"SimConfig.planner: expected one of {', '.join(PLANNERS)}, got "
                              f"{self.planner!r}")
        if self.sensor not in ("pipeline", "truth"):
            raise ConfigError(f"SimConfig.sensor: expected 'pipeline' or 'truth', got "
                             f"{self.sensor!r}")
        if not (self.rate_hz > 0 and self.time_limit_s > 0 and 0 < self.frame_scale <= 4):
            raise ConfigError("SimConfig: rate_hz and time_limit_s must be > 0, frame_scale in "
                             "(0, 4]")
        if not 0 < self.laser_fan_deg < 360:
            raise ConfigError(f"SimConfig.laser_fan_deg: expected 0..360, got "
                              f"{self.laser_fan_deg}")
        if self.wheel_slip < 0 or self.keep_frames < 0:
            raise ConfigError("SimConfig: wheel_slip and keep_frames must be >= 0")


def for_robot(config: SimConfig, robot: RobotSpec) -> SimConfig:
    """The configuration with the planners told the robot's size.

    Table 1 steers by ``RobotSpec.width_m`` and checks its turns against ``RobotSpec.length_m``
    (``PolicyConfig.robot_width_m``, ``robot_length_m``), both DWAs keep the footprint circle
    clear (``DWAConfig.robot_radius_m``). For the default robot these are the configurations'
    defaults.

    Parameters
    ----------
    config : SimConfig
    robot : lasercal.scene.RobotSpec

    Returns
    -------
    SimConfig

    Examples
    --------
    >>> for_robot(SimConfig(), RobotSpec(footprint_radius_m=0.333, width_m=0.43)).dwa.robot_radius_m
    0.333
    """
    return replace(config, policy=replace(config.policy, robot_width_m=robot.width_m,
                                          robot_length_m=robot.length_m),
                   dwa=replace(config.dwa, robot_radius_m=robot.footprint_radius_m))


@dataclass(frozen=True)
class SimEvent:
    """Something that happened in a run: ``collision``, ``reached``, ``timeout``, ``stage``, ...

    Parameters
    ----------
    t : float
        Simulated time, seconds.
    kind : str
    detail : dict
        JSON-able particulars (the stage's decision and reason, what was hit, ...).
    """

    t: float
    kind: str
    detail: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-able view."""
        return {"t": round(self.t, 4), "kind": self.kind, **self.detail}


@dataclass(frozen=True, eq=False)
class SimResult:
    """A finished run.

    Parameters
    ----------
    outcome : str
        ``reached``, ``collision``, ``stopped_short`` or ``timeout``.
    t : (N,) float array
        Time of each recorded state, seconds (the start and after every step).
    poses : (N, 3) float array
        True ``(x, y, theta)`` in frame W.
    odom : (N, 3) float array
        The planner's dead-reckoned pose, frame W (starts at the true start).
    commands : (N - 1, 2) float array
        ``(omega_l, omega_r)`` of every step, rad/s.
    decisions : tuple of str
        Per step, the decision (``keep_heading``, ..., ``dwa``, ``recovery_rotate``,
        ``recovery_back_off``).
    reasons : tuple of str
        Per step, why.
    step_stages : tuple of str
        Per step, the stage it belongs to: the decision, or ``avoid_left``/``avoid_right``
        through the turns and steering of one Table 1 detour (as the ``stage`` events name it).
    n_obstacles : (N - 1,) int array
        Obstacles in each step's FrameMap.
    events : tuple of SimEvent
    frames : tuple of (H, W, 3) uint8 arrays
        Kept images (``SimConfig.keep_frames``).
    world : World
    """

    outcome: str
    t: NDArray[np.float64]
    poses: NDArray[np.float64]
    odom: NDArray[np.float64]
    commands: NDArray[np.float64]
    decisions: tuple[str, ...]
    reasons: tuple[str, ...]
    step_stages: tuple[str, ...]
    n_obstacles: NDArray[np.int_]
    events: tuple[SimEvent, ...]
    frames: tuple[NDArray[np.uint8], ...]
    world: World

    @property
    def time_s(self) -> float:
        """Simulated duration, seconds."""
        return float(self.t[-1])

    @property
    def path_length_m(self) -> float:
        """Length of the true path, metres."""
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T)))

    @property
    def straight_line_m(self) -> float:
        """Start-to-target distance, metres (NaN without a target)."""
        if self.world.target is None:
            return float("nan")
        return float(np.hypot(*(np.subtract(self.world.target.position, self.poses[0, :2]))))

    def stages(self) -> list[str]:
        """Names of the ``stage`` events, in order.

        A stage is a decision held for five frames, except that every decision of one Table 1
        detour (its turns and its steering) is the stage ``avoid_left`` or ``avoid_right``:
        the paper's "turn left around the obstacle".
        """
        return [e.detail["stage"] for e in self.events if e.kind == "stage"]


def default_sim_rig() -> Rig:
    """The paper-like rig of the renderer's :func:`lasercal.sim.render.config.paper_laser`.

    640x480 camera, f = 600 px (56 deg across), a laser 6 cm below it tilted 5 deg down, the camera
    0.25 m above the floor on the robot's centre: the sheet meets the floor 2.17 m ahead.

    Returns
    -------
    Rig
    """
    return Rig(camera=Camera.ideal(640, 480, 600.0, name="sim"),
               laser=LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06),
               mount=Mount(height_m=0.25))


def scaled_camera(camera: Camera, scale: float) -> Camera:
    """The same camera at another image size (pixel centres at integers, so ``c' = (c+.5)s-.5``).

    Parameters
    ----------
    camera : Camera
    scale : float
        Factor on the image size (> 0).

    Returns
    -------
    Camera
    """
    if scale == 1.0:
        return camera
    K = np.array(camera.K)
    K[0, 0] *= scale
    K[1, 1] *= scale
    K[0, 2] = (K[0, 2] + 0.5) * scale - 0.5
    K[1, 2] = (K[1, 2] + 0.5) * scale - 0.5
    # distortion acts on normalised coordinates, so the coefficients (and the model) carry over
    return Camera(K=K, dist=camera.dist, width=max(1, round(camera.width * scale)),
                  height=max(1, round(camera.height * scale)), name=camera.name,
                  lens_model=camera.lens_model)


class _Stages:
    """Debounced decision changes: a stage event when a new decision holds for ``hold`` frames."""

    def __init__(self, hold: int) -> None:
        self.hold, self.count = hold, 0
        self.current: str | None = None
        self.candidate: str | None = None

    def update(self, t: float, name: str, reason: str) -> SimEvent | None:
        if name == self.current:
            self.candidate, self.count = None, 0
            return None
        if name != self.candidate:
            self.candidate, self.count, self.t0, self.reason = name, 0, t, reason
        self.count += 1
        if self.count < self.hold:
            return None
        self.current, self.candidate, self.count = name, None, 0
        return SimEvent(self.t0, "stage", {"stage": name, "reason": self.reason})


class _Planner:
    """Table 1 (with its state), DWA under a global planner, or DWA alone (module docstring)."""

    def __init__(self, config: SimConfig) -> None:
        self.config, self.state = config, PolicyState()
        pc, dp = config.policy, config.dwa_planner
        dwa = replace(dp.dwa, period_s=1.0 / config.rate_hz, d_s=pc.d_s,
                      robot_radius_m=config.dwa.robot_radius_m)
        memory = replace(pc.memory, frames=dp.memory.frames, travel_m=dp.memory.travel_m,
                         seen_within_m=dp.memory.seen_within_m)
        self.dwa_config = replace(dp, dwa=dwa, memory=memory,
                                  robot_width_m=pc.robot_width_m,
                                  target_exclusion_m=pc.target_exclusion_m, blind=pc.blind,
                                  safe_distance_m=pc.table1.safe_distance_m)
        self.dwa_state = DWAPlannerState()
        self.target_odom: tuple[float, float] | None = None
        self.vel = (0.0, 0.0)
        self.mem = (np.zeros((0, 2)), np.zeros(0, np.int_))
        self.heading0: float | None = None

    def __call__(self, reading: SensorReading, odom: NDArray) -> tuple[WheelCommand, str, str, str]:
        """Wheel command, decision, stage (a detour's side, else the decision) and reason."""
        cfg = self.config
        if cfg.planner == "table1":
            dec, self.state = decide(reading.frame_map, reading.target_robot, self.state,
                                     odom_pose=odom, config=cfg.policy)
            cmd = wheel_command(dec, config=cfg.policy, control=cfg.control, drive=cfg.drive,
                                period_s=1.0 / cfg.rate_hz)
            stage = dec.kind.value if dec.detour is None else f"avoid_{dec.detour}"
            return cmd, dec.kind.value, stage, dec.reason
        if cfg.planner == "dwa":
            step, self.dwa_state = dwa_planner_step(
                reading.frame_map, reading.target_robot, self.dwa_state, odom_pose=odom,
                drive=cfg.drive, config=self.dwa_config)
            return step.command, step.decision, step.decision, step.reason
        return self._dwa_local(reading, odom)

    def _dwa_local(self, reading: SensorReading, odom: NDArray
                   ) -> tuple[WheelCommand, str, str, str]:
        """DWA alone: a target remembered through odometry, its own obstacle memory."""
        cfg = self.config
        if reading.target_robot is not None:
            tx, ty = robot_to_world_xy(odom, [reading.target_robot])[0]
            self.target_odom = (float(tx), float(ty))
        if self.heading0 is None:
            self.heading0 = float(odom[2])
        # no target known: a point 3 m ahead along the pre-determined direction (as Table 1)
        ahead = self.heading0 - odom[2]
        goal = (3.0 * np.cos(ahead), 3.0 * np.sin(ahead))
        if self.target_odom is not None:
            gx, gy = world_to_robot_xy(odom, [self.target_odom])[0]
            goal = (float(gx), float(gy))
        dc = cfg.dwa
        self.mem = remember_points(*self.mem, reading.frame_map, odom, frames=dc.memory_frames,
                                   range_m=dc.memory_range_m, stride=dc.memory_stride)
        # this frame's points are in the scan
        mem_robot = world_to_robot_xy(odom, self.mem[0][self.mem[1] > 0])
        dwa = replace(cfg.dwa, period_s=1.0 / cfg.rate_hz, d_s=cfg.policy.d_s)
        res = dwa_command(reading.frame_map, goal, self.vel, memory_robot=mem_robot,
                          drive=cfg.drive, config=dwa)
        self.vel = (res.v_m_s, res.omega_rad_s)
        name = Decision.ARRIVED.value if res.arrived else "dwa"
        return res.command, name, name, f"{res.n_admissible} admissible arcs"


def _check_world(world: World, rig: Rig) -> None:
    if not isinstance(world, World):
        raise TypeError(f"world: expected a lasercal.scene.World, got {type(world).__name__}")
    if rig.laser is None:
        raise ConfigError("rig: has no laser plane; simulate needs a calibrated laser "
                         "(run lasercal calibrate --stripes, or use sim.default_sim_rig())")
    start = world.robot.start
    hit = footprint_collides(world, start, world.robot)
    if hit is not None:
        raise ConfigError(f"world: the robot's start {start[:2]} overlaps {hit}; move one of them")


def simulate(world: World, rig: Rig | None = None, *, config: SimConfig = SimConfig()) -> SimResult:
    """Run the closed loop until the target is reached, a collision, or the time limit.

    Parameters
    ----------
    world : World
        Obstacles, target and the robot's start pose and footprint (frame W).
    rig : Rig, optional
        Camera, laser plane and mount; :func:`default_sim_rig` when None. Scaled by
        ``config.frame_scale``.
    config : SimConfig

    Returns
    -------
    SimResult
        Trajectory, commands, per-step decisions and events (``start``, ``target_seen``,
        ``stage``, then one of ``reached``, ``collision``, ``stopped_short``, ``timeout``).

    Raises
    ------
    ValueError
        If the rig has no laser plane or the robot starts inside an obstacle.

    Examples
    --------
    >>> from lasercal.scene import Target
    >>> w = World(target=Target((1.5, 0.0)))
    >>> res = simulate(w, config=SimConfig(sensor="truth", frame_scale=0.25, time_limit_s=10))
    >>> res.outcome
    'reached'
    """
    rig = default_sim_rig() if rig is None else rig
    _check_world(world, rig)
    rig = replace(rig, camera=scaled_camera(rig.camera, config.frame_scale))
    rng = np.random.default_rng(config.rng)
    sensor: TruthSensor | PipelineSensor
    if config.sensor == "truth":
        sensor = TruthSensor(rig, world, fan_deg=config.laser_fan_deg)
    else:
        sensor = PipelineSensor(rig, world, render=config.render, laser_power=config.laser_power,
                                laser_fan_deg=config.laser_fan_deg,
                                stripe_preset=config.stripe_preset, target=config.target)
    return _run(world, sensor, _Planner(config), config, rng)


def _run(world: World, sensor: TruthSensor | PipelineSensor, planner: _Planner, config: SimConfig,
         rng: np.random.Generator) -> SimResult:
    dt, robot = 1.0 / config.rate_hz, world.robot
    pose = np.array(robot.start, dtype=np.float64)
    odom = pose.copy()
    ts, poses, odoms = [0.0], [pose], [odom]
    cmds, names, reasons, step_stages, n_obs, frames = [], [], [], [], [], []
    events = [SimEvent(0.0, "start", {"pose": [round(float(v), 4) for v in pose]})]
    stages, seen = _Stages(hold=5), False
    collides = FootprintChecker(world, robot)
    outcome = "timeout"
    for i in range(int(np.ceil(config.time_limit_s * config.rate_hz))):
        t = (i + 1) * dt
        reading = sensor(pose, rng)
        if reading.target_robot is not None and not seen:
            seen = True
            events.append(SimEvent(t - dt, "target_seen", {"target_robot": [
                round(v, 3) for v in reading.target_robot]}))
        cmd, name, stage, reason = planner(reading, odom)
        if config.keep_frames and reading.image is not None and i % config.keep_frames == 0:
            frames.append(reading.image)
        slip = 1.0 + config.wheel_slip * rng.standard_normal(2) if config.wheel_slip else (1, 1)
        pose = integrate_pose(pose, cmd.omega_l * slip[0], cmd.omega_r * slip[1], dt,
                              drive=config.drive)
        odom = integrate_pose(odom, cmd.omega_l, cmd.omega_r, dt, drive=config.drive)
        ts.append(t)
        poses.append(pose)
        odoms.append(odom)
        cmds.append((cmd.omega_l, cmd.omega_r))
        names.append(name)
        reasons.append(reason)
        step_stages.append(stage)
        n_obs.append(len(reading.frame_map.obstacles) if reading.frame_map is not None else 0)
        ev = stages.update(t - dt, stage, reason)
        if ev is not None:
            events.append(ev)
        end = _end_event(world, pose, t, name, config, collides)
        if end is not None:
            events.append(end)
            outcome = end.kind
            break
    else:
        events.append(SimEvent(ts[-1], "timeout", {"time_limit_s": config.time_limit_s}))
    return SimResult(outcome=outcome, t=np.array(ts), poses=np.array(poses), odom=np.array(odoms),
                     commands=np.array(cmds, dtype=np.float64).reshape(-1, 2),
                     decisions=tuple(names), reasons=tuple(reasons),
                     step_stages=tuple(step_stages),
                     n_obstacles=np.array(n_obs, dtype=np.int_), events=tuple(events),
                     frames=tuple(frames), world=world)


def _end_event(world: World, pose: NDArray, t: float, name: str, config: SimConfig,
               collides: FootprintChecker) -> SimEvent | None:
    hit = collides(pose)
    xy = [round(float(pose[0]), 3), round(float(pose[1]), 3)]
    if hit is not None:
        return SimEvent(t, "collision", {"with": hit, "pose": xy})
    if world.target is None:
        return None
    dist = float(np.hypot(*np.subtract(world.target.position, pose[:2])))
    if dist <= config.policy.d_s + config.reach_tolerance_m:
        return SimEvent(t, "reached", {"distance_m": round(dist, 3), "pose": xy})
    if name == Decision.ARRIVED.value:
        return SimEvent(t, "stopped_short", {"distance_m": round(dist, 3), "pose": xy})
    return None
