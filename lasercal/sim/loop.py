"""Closed-loop simulation: render what the robot's camera sees, run the pipeline, drive the robot.

Each step at ``rate_hz`` (30 Hz, the paper's rate): the renderer (:mod:`lasercal.sim.render`, fast
mode) draws the camera's view with the laser on; the pipeline of ``lasercal reconstruct``
(:class:`lasercal.sensing.reconstruct.FramePipeline`: stripe, triangulation, local map) turns it
into obstacles and a scan, :func:`lasercal.nav.target.detect_target` finds the marker;
the planner (Table 1, :mod:`lasercal.nav.policy`, or the DWA reference,
:mod:`lasercal.nav.reference`) sets the wheel speeds; exact differential-drive kinematics
(:mod:`lasercal.nav.kinematics`) move the robot. The planner sees only odometry (the commanded
wheel speeds integrated, optionally with wheel slip in the true motion), never the true pose.

``sensor="truth"`` replaces render + stripe detection by an exact ray cast of the laser sheet
(one ray per image column from the emitter, kept where the camera sees the lit point) and the
target by its true position when in view: the same FrameMap path, for quick runs and tests.

Collisions are checked every step on the robot's footprint (a circle of
``RobotSpec.footprint_radius_m``) against cylinders, boxes, walls and the target post. A run ends
with ``reached`` (true distance to the target within ``d_s + reach_tolerance_m``),
``collision``, ``stopped_short`` (the policy declared arrival elsewhere) or ``timeout``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.camera import Camera
from lasercal.errors import ConfigError
from lasercal.frames import (
    Mount,
    T_world_robot,
    apply_transform,
    robot_to_world_xy,
    world_to_robot_xy,
)
from lasercal.laser_plane import LaserPlane
from lasercal.nav.control import ControlConfig, WheelCommand
from lasercal.nav.kinematics import DriveSpec, integrate_pose
from lasercal.nav.policy import Decision, PolicyConfig, PolicyState, decide, wheel_command
from lasercal.nav.reference import DWAConfig, dwa_command, remember_points
from lasercal.nav.target import TargetConfig, detect_target
from lasercal.rig import Rig
from lasercal.scene import Box, Cylinder, RobotSpec, Target, Wall, World
from lasercal.sim.render import cast_rays

__all__ = [
    "SimConfig",
    "SimEvent",
    "SimResult",
    "robot_collides",
    "default_sim_rig",
    "events_jsonl",
    "random_world",
    "scaled_camera",
    "simulate",
    "sim_summary",
    "trajectory_csv",
]


@dataclass(frozen=True)
class SimConfig:
    """How a simulation runs.

    Parameters
    ----------
    rate_hz : float
        Frames (and control steps) per simulated second.
    time_limit_s : float
        Simulated time after which the run ends with ``timeout``.
    planner : {"table1", "dwa"}
        The paper's policy or the reference dynamic window approach, on the same FrameMap.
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
        range (paper-notes), and 60 does at 320x240 (318 of 320 columns for the default rig).
    policy, control, drive, dwa, target : configs
        Of the policy, the controllers, the robot, the reference planner and the marker detector.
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
    planner: Literal["table1", "dwa"] = "table1"
    sensor: Literal["pipeline", "truth"] = "pipeline"
    frame_scale: float = 0.5
    render: Any = None
    stripe_preset: str = "fast"
    laser_power: float = 60.0
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    drive: DriveSpec = field(default_factory=DriveSpec)
    dwa: DWAConfig = field(default_factory=DWAConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    wheel_slip: float = 0.0
    reach_tolerance_m: float = 0.15
    keep_frames: int = 0
    rng: int | None = 0

    def __post_init__(self) -> None:
        if self.planner not in ("table1", "dwa"):
            raise ConfigError(f"SimConfig.planner: expected 'table1' or 'dwa', got "
                              f"{self.planner!r}")
        if self.sensor not in ("pipeline", "truth"):
            raise ConfigError(f"SimConfig.sensor: expected 'pipeline' or 'truth', got "
                             f"{self.sensor!r}")
        if not (self.rate_hz > 0 and self.time_limit_s > 0 and 0 < self.frame_scale <= 4):
            raise ConfigError("SimConfig: rate_hz and time_limit_s must be > 0, frame_scale in "
                             "(0, 4]")
        if self.wheel_slip < 0 or self.keep_frames < 0:
            raise ConfigError("SimConfig: wheel_slip and keep_frames must be >= 0")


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
        Per step, the decision (``keep_heading``, ..., or ``dwa``).
    reasons : tuple of str
        Per step, why.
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
    return Camera(K=K, dist=camera.dist, width=max(1, round(camera.width * scale)),
                  height=max(1, round(camera.height * scale)), name=camera.name)


# ---------------------------------------------------------------------------------------------
# Geometry: footprint collisions in frame W (ray casting is lasercal.sim.render.cast_rays)


def robot_collides(world: World, xy: ArrayLike, radius: float) -> str | None:
    """What a robot footprint (a circle) at ``xy`` overlaps, or None.

    Parameters
    ----------
    world : World
    xy : (2,) tuple
        Footprint centre, frame W, metres.
    radius : float
        Footprint radius, metres.

    Returns
    -------
    str or None
        ``"cylinder0"``, ``"box1"``, ``"wall2"``, ``"target"`` or None.

    Examples
    --------
    >>> robot_collides(World(cylinders=(Cylinder((1.0, 0.0), 0.25),)), (0.6, 0.0), 0.2)
    'cylinder0'
    """
    p = np.asarray(xy, dtype=np.float64)
    for i, cyl in enumerate(world.cylinders):
        if np.hypot(*(p - cyl.center)) < radius + cyl.radius:
            return f"cylinder{i}"
    for i, box in enumerate(world.boxes):
        local = world_to_robot_xy((*box.center, box.yaw), p)[0]  # the box's own frame
        out = np.maximum(np.abs(local) - np.array(box.size[:2]) / 2, 0.0)
        if np.hypot(*out) < radius:
            return f"box{i}"
    for i, wall in enumerate(world.walls):
        a, b = np.asarray(wall.start, float), np.asarray(wall.end, float)
        e = b - a
        u = np.clip((p - a) @ e / max(e @ e, 1e-12), 0.0, 1.0)
        if np.hypot(*(p - a - u * e)) < radius:
            return f"wall{i}"
    if world.target is not None:
        if np.hypot(*(p - world.target.position)) < radius + world.target.radius:
            return "target"
    return None


# ---------------------------------------------------------------------------------------------
# Sensors: what the planner gets each frame


@dataclass(frozen=True)
class _Reading:
    frame_map: Any
    target_robot: tuple[float, float] | None
    image: NDArray[np.uint8] | None


def _target_in_robot(world: World, pose: NDArray) -> tuple[float, float]:
    assert world.target is not None
    x, y = world_to_robot_xy(pose, [world.target.position])[0]
    return float(x), float(y)


class _TruthSensor:
    """Exact laser ray cast per image column and the target's true position when in view."""

    def __init__(self, rig: Rig, world: World) -> None:
        from lasercal.sensing.localmap import LocalMapper
        from lasercal.sim.render.config import LaserSpec

        assert rig.laser is not None, "simulate() checks the rig has a laser plane"
        self.rig, self.world, cam = rig, world, rig.camera
        self.mapper = LocalMapper(rig)
        spec = LaserSpec(plane=rig.laser)
        self.emitter = np.array(spec.origin_cam)
        self.half_fan = np.deg2rad(spec.fan_deg) / 2
        self.central = np.array(spec.direction_cam)
        u = np.arange(cam.width, dtype=float)
        r1 = cam.rays(np.column_stack([u, np.full_like(u, cam.cy)]))
        r2 = cam.rays(np.column_stack([u, np.full_like(u, cam.cy + 10.0)]))
        d = np.cross(rig.laser.n, np.cross(r1, r2))
        d *= np.sign(d[:, 2:3])
        self.dirs = d / np.linalg.norm(d, axis=1, keepdims=True)
        self.dirs = self.dirs[np.arccos(np.clip(self.dirs @ self.central, -1, 1)) <= self.half_fan]

    def __call__(self, pose: NDArray, rng: np.random.Generator) -> _Reading:
        from lasercal.sensing.triangulate import Triangulated

        T_wc = T_world_robot(*pose) @ self.rig.mount.T_robot_cam
        o = np.broadcast_to(apply_transform(T_wc, self.emitter[None])[0], self.dirs.shape)
        d = self.dirs @ T_wc[:3, :3].T
        p_w = o + cast_rays(self.world, o[0], d)[:, None] * d
        ok = np.all(np.isfinite(p_w), axis=1)
        p_w = p_w[ok]
        cam_w = T_wc[:3, 3]
        to_p = p_w - cam_w
        dist = np.linalg.norm(to_p, axis=1)
        seen = cast_rays(self.world, cam_w, to_p / dist[:, None]) >= dist - 1e-4
        p_c = apply_transform(np.linalg.inv(T_wc), p_w[seen])
        uv, front = self.rig.camera.project_masked(p_c)
        cam = self.rig.camera
        inside = front & (uv[:, 1] >= -0.5) & (uv[:, 1] <= cam.height - 0.5) & (uv[:, 0] >= -0.5) \
            & (uv[:, 0] <= cam.width - 0.5)
        tri = Triangulated(p_cam=p_c[inside], valid=np.ones(int(inside.sum()), bool),
                           sigma_z=np.zeros(int(inside.sum())), uv=uv[inside])
        return _Reading(self.mapper(tri), self._target(pose, T_wc), None)

    def _target(self, pose: NDArray, T_wc: NDArray) -> tuple[float, float] | None:
        tg = self.world.target
        if tg is None:
            return None
        x, y = _target_in_robot(self.world, pose)
        foot_w = np.array([tg.position[0], tg.position[1], 0.0])
        foot_w[:2] -= tg.radius * np.array([np.cos(pose[2]), np.sin(pose[2])])
        cam_w = T_wc[:3, 3]
        p_c = apply_transform(np.linalg.inv(T_wc), foot_w[None])
        uv, front = self.rig.camera.project_masked(p_c)
        cam = self.rig.camera
        if not front[0] or not (0 <= uv[0, 0] <= cam.width - 1 and uv[0, 1] <= cam.height - 1):
            return None
        mid = foot_w + [0.0, 0.0, tg.height / 2]
        dist = float(np.linalg.norm(mid - cam_w))
        t = cast_rays(replace(self.world, target=None), cam_w, ((mid - cam_w) / dist)[None])
        return (x, y) if t[0] >= dist else None


class _PipelineSensor:
    """Render the view, detect the stripe and the target, triangulate, build the local map."""

    def __init__(self, rig: Rig, world: World, config: SimConfig) -> None:
        from lasercal.sensing.pipeline import FramePipeline
        from lasercal.sim.render import Renderer
        from lasercal.sim.render.config import DEFAULT_RENDER, LaserSpec

        self.rig, self.world, self.config = rig, world, config
        render_cfg = DEFAULT_RENDER.fast() if config.render is None else config.render
        self.renderer = Renderer(rig.camera, config=render_cfg)
        assert rig.laser is not None, "simulate() checks the rig has a laser plane"
        self.laser = LaserSpec(plane=rig.laser, power=config.laser_power)
        self.pipeline = FramePipeline(rig, preset=config.stripe_preset)  # as reconstruct

    def __call__(self, pose: NDArray, rng: np.random.Generator) -> _Reading:
        T_wc = T_world_robot(*pose) @ self.rig.mount.T_robot_cam
        view = self.renderer.world_view(self.laser, self.world, T_wc, rng=rng,
                                        stripe_truth=False)  # the same image, 1-5 ms sooner
        _, _, fm = self.pipeline(view.image)
        tgt = detect_target(view.image, self.rig.camera, mount=self.rig.mount,
                            config=self.config.target)
        return _Reading(fm, None if tgt is None else tgt.position_robot, view.image)


# ---------------------------------------------------------------------------------------------
# The loop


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
    """Table 1 (with its state) or DWA (with a target remembered through odometry)."""

    def __init__(self, config: SimConfig) -> None:
        self.config, self.state = config, PolicyState()
        self.target_odom: tuple[float, float] | None = None
        self.vel = (0.0, 0.0)
        self.mem = (np.zeros((0, 2)), np.zeros(0, np.int_))
        self.heading0: float | None = None

    def __call__(self, reading: _Reading, odom: NDArray) -> tuple[WheelCommand, str, str, str]:
        """Wheel command, decision, stage (a detour's side, else the decision) and reason."""
        cfg = self.config
        if cfg.planner == "table1":
            dec, self.state = decide(reading.frame_map, reading.target_robot, self.state,
                                     odom_pose=odom, config=cfg.policy)
            cmd = wheel_command(dec, config=cfg.policy, control=cfg.control)
            stage = dec.kind.value if dec.detour is None else f"avoid_{dec.detour}"
            return cmd, dec.kind.value, stage, dec.reason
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
    hit = robot_collides(world, start[:2], world.robot.footprint_radius_m)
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
    >>> w = World(target=Target((1.5, 0.0)))
    >>> res = simulate(w, config=SimConfig(sensor="truth", frame_scale=0.25, time_limit_s=10))
    >>> res.outcome
    'reached'
    """
    rig = default_sim_rig() if rig is None else rig
    _check_world(world, rig)
    rig = replace(rig, camera=scaled_camera(rig.camera, config.frame_scale))
    rng = np.random.default_rng(config.rng)
    sensor = _TruthSensor(rig, world) if config.sensor == "truth" else \
        _PipelineSensor(rig, world, config)
    return _run(world, sensor, _Planner(config), config, rng)


def _run(world: World, sensor: Any, planner: _Planner, config: SimConfig,
         rng: np.random.Generator) -> SimResult:
    dt, robot = 1.0 / config.rate_hz, world.robot
    pose = np.array(robot.start, dtype=np.float64)
    odom = pose.copy()
    ts, poses, odoms = [0.0], [pose], [odom]
    cmds, names, reasons, n_obs, frames = [], [], [], [], []
    events = [SimEvent(0.0, "start", {"pose": [round(float(v), 4) for v in pose]})]
    stages, seen = _Stages(hold=5), False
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
        n_obs.append(len(reading.frame_map.obstacles) if reading.frame_map is not None else 0)
        ev = stages.update(t - dt, stage, reason)
        if ev is not None:
            events.append(ev)
        end = _end_event(world, pose, t, name, config)
        if end is not None:
            events.append(end)
            outcome = end.kind
            break
    else:
        events.append(SimEvent(ts[-1], "timeout", {"time_limit_s": config.time_limit_s}))
    return SimResult(outcome=outcome, t=np.array(ts), poses=np.array(poses), odom=np.array(odoms),
                     commands=np.array(cmds, dtype=np.float64).reshape(-1, 2),
                     decisions=tuple(names), reasons=tuple(reasons),
                     n_obstacles=np.array(n_obs, dtype=np.int_), events=tuple(events),
                     frames=tuple(frames), world=world)


def _end_event(world: World, pose: NDArray, t: float, name: str,
               config: SimConfig) -> SimEvent | None:
    hit = robot_collides(world, pose[:2], world.robot.footprint_radius_m)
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


# ---------------------------------------------------------------------------------------------
# Random worlds for the benchmark


def random_world(
    rng: int | np.random.Generator | None,
    *,
    n_cylinders: int = 10,
    n_boxes: int = 2,
    walls: bool = True,
    length_m: float = 6.0,
    width_m: float = 3.0,
    clear_m: float = 0.6,
) -> World:
    """A BARN-style field: random cylinders and boxes between a start and a target, side walls.

    The robot starts at the origin facing +x; the target is ``length_m`` ahead with a small
    random lateral offset. Obstacles keep ``clear_m`` from the start, the target and each other
    (so a path about ``clear_m`` wide exists between any two, wider than the 0.4 m robot),
    which makes the field hard but, unlike a dense random field, almost always passable.

    Parameters
    ----------
    rng : int, Generator or None
        Seed.
    n_cylinders, n_boxes : int
        Obstacles to place (fewer if no room is found).
    walls : bool
        Enclose the field: side walls at ``y = +-width_m / 2``, end walls 0.7 m behind the start
        and 0.8 m beyond the target.
    length_m, width_m : float
        Field size, metres.
    clear_m : float
        Minimum free distance between obstacles, and from the start and target.

    Returns
    -------
    World
    """
    g = np.random.default_rng(rng)
    target = (length_m, float(g.uniform(-0.3, 0.3) * width_m / 2))
    placed: list[tuple[float, float, float]] = []  # (x, y, bounding radius)
    cylinders, boxes = [], []
    for kind in ["c"] * n_cylinders + ["b"] * n_boxes:
        for _ in range(50):
            x = float(g.uniform(0.8, length_m - 0.6))
            y = float(g.uniform(-width_m / 2 + 0.3, width_m / 2 - 0.3))
            if kind == "c":
                r = float(g.uniform(0.08, 0.3))
            else:
                sx, sy = float(g.uniform(0.2, 0.6)), float(g.uniform(0.2, 0.6))
                r = float(np.hypot(sx, sy) / 2)
            far = all(np.hypot(x - px, y - py) >= r + pr + clear_m for px, py, pr in placed)
            if far and np.hypot(x, y) >= r + clear_m and \
                    np.hypot(x - target[0], y - target[1]) >= r + clear_m:
                placed.append((x, y, r))
                if kind == "c":
                    cylinders.append(Cylinder((x, y), r, height=float(g.uniform(0.4, 1.0))))
                else:
                    boxes.append(Box((x, y), (sx, sy, float(g.uniform(0.3, 0.8))),
                                     yaw=float(g.uniform(0, np.pi))))
                break
    wall_list: tuple[Wall, ...] = ()
    if walls:
        x0, x1, y1 = -0.7, length_m + 0.8, width_m / 2
        wall_list = (Wall((x0, y1), (x1, y1)), Wall((x0, -y1), (x1, -y1)),
                     Wall((x0, -y1), (x0, y1)), Wall((x1, -y1), (x1, y1)))
    return World(cylinders=tuple(cylinders), boxes=tuple(boxes), walls=wall_list,
                 target=Target(target), robot=RobotSpec())


# ---------------------------------------------------------------------------------------------
# Outputs


def trajectory_csv(result: SimResult) -> str:
    """``trajectory.csv`` of a run: the true and dead-reckoned pose and the command per state.

    Parameters
    ----------
    result : SimResult

    Returns
    -------
    str
        Columns ``t,x,y,theta,odom_x,odom_y,odom_theta,omega_l,omega_r,decision`` (the command
        and decision that led to the state; empty on the first row).
    """
    rows = ["t,x,y,theta,odom_x,odom_y,odom_theta,omega_l,omega_r,decision"]
    for i in range(len(result.t)):
        p, o = result.poses[i], result.odom[i]
        tail = ",,," if i == 0 else (f",{result.commands[i - 1, 0]:.4f},"
                                     f"{result.commands[i - 1, 1]:.4f},{result.decisions[i - 1]}")
        rows.append(f"{result.t[i]:.4f},{p[0]:.5f},{p[1]:.5f},{p[2]:.5f},{o[0]:.5f},{o[1]:.5f},"
                    f"{o[2]:.5f}" + tail)
    return "\n".join(rows) + "\n"


def events_jsonl(result: SimResult) -> str:
    """``events.jsonl`` of a run: one JSON object per event, in time order.

    Parameters
    ----------
    result : SimResult

    Returns
    -------
    str
    """
    import json

    return "".join(json.dumps(e.as_dict()) + "\n" for e in result.events)


def sim_summary(result: SimResult) -> dict[str, Any]:
    """JSON-able summary of a run: outcome, time, path length, stages.

    Parameters
    ----------
    result : SimResult

    Returns
    -------
    dict
    """
    return {"outcome": result.outcome, "time_s": round(result.time_s, 3),
            "path_length_m": round(result.path_length_m, 3),
            "straight_line_m": round(result.straight_line_m, 3)
            if np.isfinite(result.straight_line_m) else None,
            "stages": result.stages(), "n_steps": int(len(result.decisions)),
            "final_pose": [round(float(v), 4) for v in result.poses[-1]]}
