"""What the simulated robot's planner gets each frame: a local map and the target, if seen.

:class:`PipelineSensor` renders the camera's view (fast mode) and runs it through the pipeline of
``lasercal reconstruct`` (:class:`lasercal.sensing.pipeline.FramePipeline`) and the target
detector. :class:`TruthSensor` replaces render and stripe detection by an exact ray cast of the
laser sheet (one ray per image column from the emitter, kept where the camera sees the lit
point; :class:`lasercal.sim.render.RayCaster`, built once per world) and the target by its true
position when in view: the same FrameMap path, for quick runs and tests.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from lasercal.frames import T_world_robot, apply_transform, world_to_robot_xy
from lasercal.nav.target import TargetConfig, detect_target
from lasercal.rig import Rig
from lasercal.scene import World
from lasercal.sensing.localmap import FrameMap
from lasercal.sensing.triangulate import Triangulated
from lasercal.sim.render import RayCaster
from lasercal.sim.render.config import RenderConfig

__all__ = ["PipelineSensor", "SensorReading", "TruthSensor"]

_FAR = 1e300  # metres: a ray parameter (of a unit ray) or a coordinate far below overflow


@dataclass(frozen=True)
class SensorReading:
    """What the planner gets in one frame.

    Parameters
    ----------
    frame_map : FrameMap
        The frame's local map.
    target_robot : (x, y) or None
        The target's floor position in the robot frame when it is seen, metres.
    image : (H, W, 3) uint8 array or None
        The rendered view (None for the exact ray cast).
    """

    frame_map: FrameMap
    target_robot: tuple[float, float] | None
    image: NDArray[np.uint8] | None


def _target_in_robot(world: World, pose: NDArray) -> tuple[float, float]:
    assert world.target is not None
    x, y = world_to_robot_xy(pose, [world.target.position])[0]
    return float(x), float(y)


class TruthSensor:
    """Exact laser ray cast per image column and the target's true position when in view.

    Parameters
    ----------
    rig : Rig
        With a laser plane; the camera decides which lit points are in view.
    world : World
    fan_deg : float
        Full fan angle of the sheet, degrees
        (:attr:`lasercal.sim.render.config.LaserSpec.fan_deg`).
    """

    def __init__(self, rig: Rig, world: World, *, fan_deg: float = 70.0) -> None:
        from lasercal.sensing.localmap import LocalMapper
        from lasercal.sim.render.config import LaserSpec

        assert rig.laser is not None, "simulate() checks the rig has a laser plane"
        self.rig, self.world, cam = rig, world, rig.camera
        self.mapper = LocalMapper(rig)
        spec = LaserSpec(plane=rig.laser, fan_deg=fan_deg)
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
        self._cast = RayCaster(world)
        self._cast_past_target = RayCaster(replace(world, target=None))  # the target's own check
        self._T_robot_cam = rig.mount.T_robot_cam
        self._size = (cam.width, cam.height)

    def __call__(self, pose: NDArray, rng: np.random.Generator) -> SensorReading:
        """The reading at the robot's true pose ``(x, y, theta)``, frame W (``rng`` unused)."""
        T_wc = T_world_robot(*pose) @ self._T_robot_cam
        T_cw = np.linalg.inv(T_wc)
        o = apply_transform(T_wc, self.emitter[None])[0]
        d = self.dirs @ T_wc[:3, :3].T
        p_w = _hits(o, self._cast(o, d), d)
        cam_w = T_wc[:3, 3]
        to_p = p_w - cam_w
        dist = _norm_rows(to_p)
        # a hit beyond the point is no occluder: the cast need not reach past it
        seen = self._cast(cam_w, to_p / dist[:, None], max_t=dist) >= dist - 1e-4
        p_c = apply_transform(T_cw, p_w if seen.all() else p_w[seen])
        uv, front = self.rig.camera.project_masked(p_c)
        w, h = self._size
        inside = front & (uv[:, 1] >= -0.5) & (uv[:, 1] <= h - 0.5) & (uv[:, 0] >= -0.5) \
            & (uv[:, 0] <= w - 0.5)
        if not inside.all():
            p_c, uv = p_c[inside], uv[inside]
        tri = Triangulated(p_cam=p_c, valid=np.ones(len(p_c), bool), sigma_z=np.zeros(len(p_c)),
                           uv=uv)
        return SensorReading(self.mapper(tri), self._target(pose, T_wc, T_cw), None)

    def _target(self, pose: NDArray, T_wc: NDArray, T_cw: NDArray) -> tuple[float, float] | None:
        tg = self.world.target
        if tg is None:
            return None
        foot_w = np.array([tg.position[0], tg.position[1], 0.0])
        foot_w[:2] -= tg.radius * np.array([np.cos(pose[2]), np.sin(pose[2])])
        uv, front = self.rig.camera.project_masked(apply_transform(T_cw, foot_w[None]))
        w, h = self._size
        if not front[0] or not (0 <= uv[0, 0] <= w - 1 and uv[0, 1] <= h - 1):
            return None
        cam_w = T_wc[:3, 3]
        mid = foot_w + [0.0, 0.0, tg.height / 2]
        dist = float(np.linalg.norm(mid - cam_w))
        t = self._cast_past_target(cam_w, ((mid - cam_w) / dist)[None], max_t=dist)
        return _target_in_robot(self.world, pose) if t[0] >= dist else None


def _hits(o: NDArray[np.float64], t: NDArray[np.float64],
          d: NDArray[np.float64]) -> NDArray[np.float64]:
    """The finite points ``o + t d`` (rows, frame W) of rays ``d`` (unit, (N, 3)) from ``o``."""
    p = o + t[:, None] * d
    # every t and o well below overflow (NaN, inf are not): every row finite, as the check finds
    if (np.abs(t) < _FAR).all() and (np.abs(o) < _FAR).all():
        return p
    return p[np.isfinite(p).all(axis=1)]


def _norm_rows(v: NDArray[np.float64]) -> NDArray[np.float64]:
    """``np.linalg.norm(v, axis=1)`` to the bit: its sum over three, in order, is this one."""
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    return np.sqrt(x * x + y * y + z * z)


class PipelineSensor:
    """Render the view, detect the stripe and the target, triangulate, build the local map.

    Parameters
    ----------
    rig : Rig
        With a laser plane.
    world : World
    render : RenderConfig, optional
        Default: the renderer's fast mode.
    laser_power : float
        The simulated projector's power (:class:`lasercal.sim.render.config.LaserSpec`).
    laser_fan_deg : float
        Its full fan angle, degrees.
    stripe_preset : str
        Stripe detector preset.
    target : TargetConfig, optional
        Target marker detection.
    rows_only : bool
        Render only the rows the stripe detector searches
        (:func:`lasercal.sensing.triangulate.plane_region`) and the target's
        (:meth:`lasercal.sim.render.Renderer.world_view`'s ``rows``): the same stripe and
        target in less time, the rest of the image flat; the sensor noise's level then
        follows the rendered rows, so the images are not bit-identical to full renders.
    """

    def __init__(self, rig: Rig, world: World, *, render: RenderConfig | None = None,
                 laser_power: float, laser_fan_deg: float = 70.0,
                 stripe_preset: str = "default",
                 target: TargetConfig | None = None, rows_only: bool = False) -> None:
        from lasercal.sensing.pipeline import FramePipeline
        from lasercal.sim.render import Renderer
        from lasercal.sim.render.config import DEFAULT_RENDER, LaserSpec

        self.rig, self.world = rig, world
        self.target = TargetConfig() if target is None else target
        self.renderer = Renderer(rig.camera, config=DEFAULT_RENDER.fast() if render is None
                                 else render)
        assert rig.laser is not None, "simulate() checks the rig has a laser plane"
        self.laser = LaserSpec(plane=rig.laser, power=laser_power, fan_deg=laser_fan_deg)
        # as reconstruct; the simulated laser is red (LaserSpec's colour)
        self.pipeline = FramePipeline(rig, preset=stripe_preset, color="red")
        region = self.pipeline.region
        self.rows = (region[0], region[1]) if rows_only and region is not None else None

    def __call__(self, pose: NDArray, rng: np.random.Generator) -> SensorReading:
        """The reading at the robot's true pose ``(x, y, theta)``, frame W (``rng``: noise)."""
        T_wc = T_world_robot(*pose) @ self.rig.mount.T_robot_cam
        view = self.renderer.world_view(self.laser, self.world, T_wc, rng=rng,
                                        stripe_truth=False,  # the same image, 1-5 ms sooner
                                        rows=self.rows)
        _, _, fm = self.pipeline(view.image)
        tgt = detect_target(view.image, self.rig.camera, mount=self.rig.mount,
                            config=self.target)
        return SensorReading(fm, None if tgt is None else tgt.position_robot, view.image)
