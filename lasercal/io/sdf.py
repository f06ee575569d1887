"""Gazebo SDF worlds read into :class:`lasercal.scene.World`: static cylinders and boxes.

A Gazebo world (``.world``, SDF 1.4 to 1.9) lists models; each model has links, each link
collision and visual elements with a geometry. What lasercal can stand on its floor becomes an
obstacle: a static model's ``cylinder`` with a vertical axis becomes a
:class:`~lasercal.scene.Cylinder`, a ``box`` turned only about z a :class:`~lasercal.scene.Box`.
The pose of each element is the model pose, then the link pose, then the element's own pose,
composed (nested models compose theirs too); a world's ``<state>`` block, which Gazebo applies
on loading, overrides a model's pose. A link's collision geometry is used; its visuals only when
it has no collision element. Only what stands above the floor is kept: an obstacle's height is
the top of its geometry (a cylinder centred at z = 0 is half sunk and as tall as half its
length).

Everything else is listed and skipped with one :class:`~lasercal.errors.LasercalWarning` naming
it: models that are not static, ``<include>`` elements (their model files are not read), actors,
meshes, spheres and other shapes, tilted cylinders and boxes, geometry wholly under the floor,
floating geometry, scaled models. A ``plane`` facing up at z = 0 is the ground plane: lasercal's
floor. An obstacle's albedo is the mean of its link's visual diffuse colour (0.6 without one).

Gazebo worlds say nothing of the robot's start or goal: :func:`read_sdf_world` takes them (and
the robot's size, :func:`robot_from_size`) as arguments, and a benchmark's reference path
(:func:`read_reference_path`: BARN ships one per world, in grid cells) as well.
"""

from __future__ import annotations

import math
import os
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from lasercal.errors import LasercalWarning, WorldFileError
from lasercal.scene import Box, Cylinder, RobotSpec, Target, World

__all__ = ["ROBOT_PRESETS", "SdfImport", "loads_sdf_world", "read_reference_path", "read_sdf_world",
           "robot_from_size"]

#: Robot footprints by name: width and length, metres (Clearpath's Jackal: 0.43 m x 0.508 m).
ROBOT_PRESETS: dict[str, tuple[float, float]] = {"jackal": (0.43, 0.508)}

_MAX_BYTES = 64 * 1024 * 1024
_TILT_TOL = 1e-6  # |cos| of an axis off vertical, for poses written with 6 decimals
_FLOOR_TOL_M = 1e-3


@dataclass(frozen=True)
class SdfImport:
    """What :func:`read_sdf_world` made of a Gazebo world.

    Parameters
    ----------
    world : World
        Obstacles, with the start, target and robot given to the reader.
    skipped : tuple of str
        ``"name (reason)"`` of each model or element that was not imported.
    n_models : int
        Models in the world, the ground plane included.
    """

    world: World
    skipped: tuple[str, ...]
    n_models: int


def robot_from_size(width_m: float, length_m: float, *,
                    start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> RobotSpec:
    """A robot of a rectangular body, and the circle around it for the planners.

    The closed loop checks collisions on the rectangle (:mod:`lasercal.sim.collision`); the
    planners keep the circle through its corners clear, which never misses a contact the
    rectangle would make.

    Parameters
    ----------
    width_m, length_m : float
        Footprint across and along the heading, metres (> 0).
    start : (x, y, theta)
        Start pose, frame W, metres and radians.

    Returns
    -------
    RobotSpec
        ``footprint_radius_m = hypot(width, length) / 2``, ``width_m`` and ``length_m``.

    Raises
    ------
    WorldFileError
        If a size is not a positive finite number.

    Examples
    --------
    >>> round(robot_from_size(*ROBOT_PRESETS["jackal"]).footprint_radius_m, 3)
    0.333
    """
    if not (math.isfinite(width_m) and math.isfinite(length_m) and width_m > 0 and length_m > 0):
        raise WorldFileError(f"robot size: expected positive widths and lengths in metres, got "
                             f"{width_m} x {length_m}")
    return RobotSpec(start=start, footprint_radius_m=math.hypot(width_m, length_m) / 2,
                     width_m=width_m, length_m=length_m)


def read_reference_path(path: str | os.PathLike[str], *,
                        cells: tuple[float, float, float] | None = None
                        ) -> tuple[tuple[float, float], ...]:
    """Waypoints of a reference path from a ``.npy`` array or a text file of ``x,y`` rows.

    Parameters
    ----------
    path : path-like
        ``.npy`` (an (N, 2) numeric array) or text (``.csv``, ``.txt``: two comma-separated
        columns per line).
    cells : (scale, x0, y0), optional
        The file holds grid cells: ``x' = scale * x + x0``, ``y' = scale * y + y0`` (metres).
        BARN's ``path_N.npy``: ``(0.15, -4.575, 5.075)``. None: the file is in metres.

    Returns
    -------
    tuple of (x, y)
        Metres, frame W, rounded to the micrometre.

    Raises
    ------
    WorldFileError
        If the file cannot be read as (N, 2) finite numbers, N >= 1.
    """
    path = Path(path)
    try:
        if path.suffix.lower() == ".npy":
            arr = np.load(path, allow_pickle=False)
        else:
            arr = np.loadtxt(path, delimiter=",", ndmin=2)
    except ValueError as err:  # not an array file, or text that is not numbers
        raise WorldFileError(f"{path}: not a reference path ({err})") from None
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1 or \
            not np.issubdtype(arr.dtype, np.number) or not np.all(np.isfinite(arr)):
        raise WorldFileError(f"{path}: a reference path is (N, 2) finite numbers, got an array "
                             f"of shape {arr.shape} and type {arr.dtype}")
    xy = arr.astype(np.float64)
    if cells is not None:
        scale, x0, y0 = cells
        xy = xy * scale + np.array([x0, y0])
    return tuple((round(float(x), 6), round(float(y), 6)) for x, y in xy)


def read_sdf_world(path: str | os.PathLike[str], *,
                   robot: RobotSpec | None = None,
                   goal: tuple[float, float] | None = None,
                   reference_path: tuple[tuple[float, float], ...] = ()) -> SdfImport:
    """Read a Gazebo SDF world file (module docstring: what is kept and what is skipped).

    Parameters
    ----------
    path : path-like
        The ``.world`` / ``.sdf`` file.
    robot : RobotSpec, optional
        Start pose and footprint (default ``RobotSpec()``: the origin facing +x).
    goal : (x, y), optional
        Where the target marker stands, frame W, metres; None: no target.
    reference_path : tuple of (x, y)
        A benchmark's reference waypoints (``World.reference_path``), metres.

    Returns
    -------
    SdfImport

    Raises
    ------
    WorldFileError
        If the file is not XML, not SDF, holds no world, or a number cannot be read.

    Warns
    -----
    LasercalWarning
        Once, naming every skipped model or element.
    """
    path = Path(path)
    if path.stat().st_size > _MAX_BYTES:
        raise WorldFileError(f"{path}: larger than {_MAX_BYTES // 2**20} MB; not a world file")
    return loads_sdf_world(path.read_text(encoding="utf-8", errors="replace"), source=str(path),
                           robot=robot, goal=goal, reference_path=reference_path)


def loads_sdf_world(text: str, *, source: str = "SDF world",
                    robot: RobotSpec | None = None,
                    goal: tuple[float, float] | None = None,
                    reference_path: tuple[tuple[float, float], ...] = ()) -> SdfImport:
    """Parse SDF text; the arguments of :func:`read_sdf_world`, ``source`` naming it in errors.

    Parameters
    ----------
    text : str
    source : str
    robot, goal, reference_path
        As :func:`read_sdf_world`.

    Returns
    -------
    SdfImport

    Examples
    --------
    >>> sdf = '''<sdf version="1.6"><world name="w"><model name="post"><static>1</static>
    ...   <pose>2 0 0.5 0 0 0</pose><link name="l"><collision name="c"><geometry>
    ...   <cylinder><radius>0.1</radius><length>1</length></cylinder>
    ...   </geometry></collision></link></model></world></sdf>'''
    >>> loads_sdf_world(sdf).world.cylinders[0]
    Cylinder(center=(2.0, 0.0), radius=0.1, height=1.0, albedo=0.6)
    """
    world_el = _world_element(text, source)
    states = _state_poses(world_el, source)
    cylinders: list[Cylinder] = []
    boxes: list[Box] = []
    skipped: list[str] = []
    models = world_el.findall("model")
    for model in models:
        for name, obj in _model_objects(model, np.eye(4), states, source, top=True):
            if isinstance(obj, Cylinder):
                cylinders.append(obj)
            elif isinstance(obj, Box):
                boxes.append(obj)
            elif obj is not None:
                skipped.append(f"{name} ({obj})")
    for el in world_el.findall("include"):
        skipped.append(f"{el.findtext('name') or el.findtext('uri') or 'include'} "
                       "(an <include>: its model file is not read)")
    for el in world_el.findall("actor"):
        skipped.append(f"{el.get('name', 'actor')} (an actor: it moves)")
    if skipped:
        shown = "; ".join(skipped[:20]) + (f"; and {len(skipped) - 20} more"
                                           if len(skipped) > 20 else "")
        warnings.warn(f"{source}: skipped {len(skipped)} model(s) or element(s) lasercal cannot "
                      f"represent: {shown}", LasercalWarning, stacklevel=2)
    world = World(cylinders=tuple(cylinders), boxes=tuple(boxes),
                  target=None if goal is None else Target((float(goal[0]), float(goal[1]))),
                  robot=RobotSpec() if robot is None else robot,
                  reference_path=tuple(reference_path))
    return SdfImport(world=world, skipped=tuple(skipped), n_models=len(models))


def _world_element(text: str, source: str) -> ET.Element:
    if "<!DOCTYPE" in text or "<!ENTITY" in text:  # no entity expansion (billion laughs)
        raise WorldFileError(f"{source}: has a DOCTYPE or ENTITY declaration; SDF worlds do not")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as err:
        raise WorldFileError(f"{source}: not well-formed XML ({err})") from None
    if root.tag != "sdf":
        raise WorldFileError(f"{source}: the root element is <{root.tag}>, expected <sdf> (a "
                             "Gazebo SDF world)")
    world_el = root.find("world")
    if world_el is None:
        raise WorldFileError(f"{source}: <sdf> holds no <world> (a model file, not a world?)")
    return world_el


def _state_poses(world_el: ET.Element, source: str) -> dict[str, tuple[NDArray, NDArray]]:
    """Model name -> (pose, scale) from the world's ``<state>`` block, which Gazebo applies."""
    out = {}
    for model in world_el.findall("state/model"):
        pose_el = model.find("pose")
        if pose_el is None or not model.get("name"):
            continue
        scale = _numbers(model.findtext("scale") or "1 1 1", 3, f"{model.get('name')} scale",
                         source)
        out[str(model.get("name"))] = (_pose_matrix(pose_el, source), scale)
    return out


def _model_objects(model: ET.Element, T_parent: NDArray, states: dict, source: str, *,
                   top: bool) -> Iterator[tuple[str, Cylinder | Box | str | None]]:
    """``(name, obstacle)`` for each usable geometry; ``(name, reason)`` for what is skipped."""
    name = model.get("name", "model")
    pose_el = model.find("pose")
    T = T_parent @ (np.eye(4) if pose_el is None else _pose_matrix(pose_el, source))
    if top and name in states:
        T, scale = states[name]
        if not np.allclose(scale, 1.0):
            yield name, "scaled in the world's state"
            return
    if model.findtext("static", "0").strip().lower() not in ("1", "true") and top:
        yield name, "not static"
        return
    for nested in model.findall("model"):
        yield from _model_objects(nested, T, states, source, top=False)
    for include in model.findall("include"):
        yield f"{name}/{include.findtext('uri') or 'include'}", "an <include>: not read"
    for link in model.findall("link"):
        link_pose = link.find("pose")
        T_link = T @ (np.eye(4) if link_pose is None else _pose_matrix(link_pose, source))
        albedo = _albedo(link)
        for el in link.findall("collision") or link.findall("visual"):
            label = f"{name}/{link.get('name', 'link')}/{el.get('name', el.tag)}"
            el_pose = el.find("pose")
            T_el = T_link @ (np.eye(4) if el_pose is None else _pose_matrix(el_pose, source))
            yield label, _geometry(el.find("geometry"), T_el, albedo, label, source)


def _geometry(geom: ET.Element | None, T: NDArray, albedo: float, label: str,
              source: str) -> Cylinder | Box | str | None:
    """The obstacle of one geometry at ``T`` (frame W), a reason to skip it, or None (floor)."""
    shape = None if geom is None else next(iter(geom), None)
    if shape is None:
        return "no geometry"
    if shape.tag == "plane":
        normal = _numbers(shape.findtext("normal") or "0 0 1", 3, f"{label} normal", source)
        up = T[:3, :3] @ normal
        if abs(T[2, 3]) <= _FLOOR_TOL_M and up[2] > 1 - _TILT_TOL:
            return None
        return "a plane that is not the floor"
    if shape.tag not in ("cylinder", "box"):
        return f"{shape.tag} geometry"
    if abs(T[2, 2]) < 1 - _TILT_TOL:
        return f"a tilted {shape.tag}"
    if shape.tag == "cylinder":
        radius = _number(shape, "radius", label, source)
        half = _number(shape, "length", label, source) / 2
    else:
        sx, sy, sz = _numbers(shape.findtext("size") or "", 3, f"{label} size", source)
        if min(sx, sy, sz) <= 0:
            raise WorldFileError(f"{source}: {label}: box <size> {sx} {sy} {sz}, expected > 0")
        half = sz / 2
    bottom, top = T[2, 3] - half, T[2, 3] + half
    if top <= _FLOOR_TOL_M:
        return f"a {shape.tag} under the floor"
    if bottom > _FLOOR_TOL_M:
        return f"a {shape.tag} floating {bottom:.3f} m above the floor"
    center = (float(T[0, 3]), float(T[1, 3]))
    if shape.tag == "cylinder":
        return Cylinder(center, float(radius), height=float(top), albedo=albedo)
    yaw = math.atan2(T[1, 0], T[0, 0])
    return Box(center, (float(sx), float(sy), float(top)), yaw=yaw, albedo=albedo)


def _albedo(link: ET.Element) -> float:
    """Mean of the link's first visual's diffuse colour when it gives one, else lasercal's 0.6."""
    text = link.findtext("visual/material/diffuse")
    vals = [float(v) for v in (text or "").split()[:3] if _is_float(v)]
    return float(np.clip(np.mean(vals), 0.0, 1.0)) if len(vals) == 3 else 0.6


def _is_float(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def _pose_matrix(pose_el: ET.Element, source: str) -> NDArray[np.float64]:
    """4x4 of an SDF ``<pose>``: ``x y z roll pitch yaw``, R = Rz(yaw) Ry(pitch) Rx(roll)."""
    x, y, z, roll, pitch, yaw = _numbers(pose_el.text or "", 6, "pose", source)
    if pose_el.get("degrees", "false").strip().lower() == "true":
        roll, pitch, yaw = np.deg2rad([roll, pitch, yaw])
    frame = (pose_el.get("relative_to") or pose_el.get("frame") or "").strip()
    if frame not in ("", "world"):
        raise WorldFileError(f"{source}: a pose relative to frame {frame!r}; only poses in their "
                             "parent's frame are read")
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    T = np.eye(4)
    T[:3, :3] = [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                 [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                 [-sp, cp * sr, cp * cr]]
    T[:3, 3] = (x, y, z)
    return T


def _number(shape: ET.Element, tag: str, label: str, source: str) -> float:
    value = _numbers(shape.findtext(tag) or "", 1, f"{label} {tag}", source)[0]
    if value <= 0:
        raise WorldFileError(f"{source}: {label}: <{tag}> is {value}, expected > 0")
    return value


def _numbers(text: str, size: int, what: str, source: str) -> NDArray[np.float64]:
    parts = text.split()
    if len(parts) != size or not all(_is_float(p) for p in parts):
        raise WorldFileError(f"{source}: {what}: {text.strip()!r}, expected {size} finite "
                             "numbers")
    return np.array([float(p) for p in parts])
