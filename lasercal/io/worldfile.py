"""World files: the YAML form of :class:`lasercal.scene.World`, read with line-numbered errors.

Schema (every field but ``cylinders``/``boxes``/``walls`` entries' geometry is optional)::

    format_version: 1
    floor: {albedo: 0.35}
    robot: {start: [0.0, 0.0, 0.0], footprint_radius_m: 0.2, width_m: 0.40}   # x, y, theta_deg
                                   # optional length_m: collisions on the body's rectangle
    target: {position: [4.2, 0.3], radius: 0.08, height: 0.30, color: [0.05, 0.6, 0.1]}
    cylinders:
      - {center: [1.5, -0.05], radius: 0.25, height: 0.6, albedo: 0.6}
    boxes:
      - {center: [2.0, 0.5], size: [0.4, 0.3, 0.5], yaw_deg: 0, albedo: 0.6}
    walls:
      - {start: [0, 2], end: [5, 2], height: 1.0, albedo: 0.7}
    reference_path: [[0.5, 0.1], [2.0, 0.6]]   # optional: a benchmark's reference waypoints
    rig: rig.yaml            # optional, relative to this file

World frame W: metres, z up, floor at z = 0; the robot's start heading is in degrees in the file
and radians in :class:`~lasercal.scene.RobotSpec`. Unknown keys are errors, so a typo is caught.
``reference_path`` (``World.reference_path``) and the robot's ``length_m`` are written only
when the world has them, so files without them read as before.
The text is read by :mod:`lasercal.io.yaml_reader`: no anchors or aliases, at most 10 MB, in time
linear in its size.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml

from lasercal.errors import WorldFileError
from lasercal.io.yaml_reader import Located, loads_yaml_located, read_yaml_text
from lasercal.scene import Box, Cylinder, RobotSpec, Target, Wall, World

__all__ = ["dump_world", "load_world", "loads_world"]

_TOP = {"format_version", "floor", "robot", "target", "cylinders", "boxes", "walls", "rig",
        "reference_path"}


class _Fields:
    """Typed access to one mapping of the world file."""

    def __init__(self, node: Located, where: str, source: str, allowed: set[str]) -> None:
        self.source, self.where, self.line = source, where, node.line
        if not isinstance(node.value, dict):
            raise self.error(node, "expected a mapping")
        self.map: dict[str, Located] = node.value
        for key, child in self.map.items():
            if key not in allowed:
                raise self.error(child, f"unknown field '{key}' (expected one of "
                                        f"{', '.join(sorted(allowed))})")

    def missing(self, key: str) -> WorldFileError:
        return WorldFileError(f"{self.source}:{self.line}: {self.where}: missing field '{key}'")

    def error(self, node: Located, problem: str) -> WorldFileError:
        return WorldFileError(f"{self.source}:{node.line}: {self.where}: {problem}")

    def number(self, key: str, default: float | None = None, *, positive: bool = False) -> float:
        if key not in self.map:
            if default is None:
                raise self.missing(key)
            return default
        n = self.map[key]
        v = n.value
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.error(n, f"'{key}' is {v!r}, expected a finite number")
        if positive and v <= 0:
            raise self.error(n, f"'{key}' is {v}, expected a positive number")
        return float(v)

    def vector(self, key: str, size: int, default: tuple[float, ...] | None = None
               ) -> tuple[float, ...]:
        if key not in self.map:
            if default is None:
                raise self.missing(key)
            return default
        n = self.map[key]
        vals = _finite_numbers(n, size)
        if vals is None:
            raise self.error(n, f"'{key}' expected {size} finite numbers")
        return vals

    def xy(self, key: str, default: tuple[float, float] | None = None) -> tuple[float, float]:
        x, y = self.vector(key, 2, default)
        return x, y

    def xyz(self, key: str, default: tuple[float, float, float] | None = None
            ) -> tuple[float, float, float]:
        x, y, z = self.vector(key, 3, default)
        return x, y, z


def _finite_numbers(node: Located, size: int) -> tuple[float, ...] | None:
    """The ``size`` finite numbers of a YAML list, or None if it is anything else."""
    items = node.value if isinstance(node.value, list) else None
    vals = [c.value for c in items] if items is not None else []
    ok = items is not None and len(vals) == size and all(
        isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        for v in vals)
    return tuple(float(v) for v in vals) if ok else None


def loads_world(text: str, *, source: str = "world file") -> World:
    """Parse world-file text.

    Parameters
    ----------
    text : str
        YAML text.
    source : str
        Name used in error messages (usually the path).

    Returns
    -------
    World

    Raises
    ------
    WorldFileError
        Naming the source, the line and the field.
    """
    root = loads_yaml_located(text, source=source, error=WorldFileError)
    if root is None:
        raise WorldFileError(f"{source}: the file is empty")
    top = _Fields(root, "world", source, _TOP)
    floor = (_Fields(top.map["floor"], "floor", source, {"albedo"}).number("albedo", 0.35)
             if "floor" in top.map else 0.35)
    robot = RobotSpec()
    if "robot" in top.map:
        f = _Fields(top.map["robot"], "robot", source, {"start", "footprint_radius_m", "width_m",
                                                      "length_m"})
        x, y, th = f.vector("start", 3, (0.0, 0.0, 0.0))
        robot = RobotSpec(start=(x, y, math.radians(th)),
                          footprint_radius_m=f.number("footprint_radius_m", 0.2, positive=True),
                          width_m=f.number("width_m", 0.40, positive=True),
                          length_m=(f.number("length_m", 0.0, positive=True)
                                    if "length_m" in f.map else None))
    target = None
    if "target" in top.map:
        f = _Fields(top.map["target"], "target", source, {"position", "radius", "height", "color"})
        target = Target(position=f.xy("position"),
                        radius=f.number("radius", 0.08, positive=True),
                        height=f.number("height", 0.30, positive=True),
                        color=f.xyz("color", (0.05, 0.6, 0.1)))
    rig = None
    if "rig" in top.map:
        if not isinstance(top.map["rig"].value, str):
            raise top.error(top.map["rig"], "'rig' expected a file name")
        rig = top.map["rig"].value
    return World(floor_albedo=floor, boxes=_items(top, "boxes"), cylinders=_items(top, "cylinders"),
                 walls=_items(top, "walls"), target=target, robot=robot, rig=rig,
                 reference_path=_points(top, "reference_path"))


def _points(top: _Fields, key: str) -> tuple[tuple[float, float], ...]:
    """A list of ``[x, y]`` pairs (empty when the key is absent)."""
    if key not in top.map:
        return ()
    node = top.map[key]
    if not isinstance(node.value, list):
        raise top.error(node, f"'{key}' expected a list of [x, y] pairs")
    points = []
    for i, item in enumerate(node.value):
        xy = _finite_numbers(item, 2)
        if xy is None:
            raise top.error(item, f"'{key}[{i}]' expected 2 finite numbers")
        points.append((xy[0], xy[1]))
    return tuple(points)


def _items(top: _Fields, key: str) -> tuple[Any, ...]:
    if key not in top.map:
        return ()
    node = top.map[key]
    if not isinstance(node.value, list):
        raise top.error(node, f"'{key}' expected a list")
    make, fields = _OBJECTS[key]
    return tuple(make(_Fields(child, f"{key}[{i}]", top.source, fields))
                 for i, child in enumerate(node.value))


def _cylinder(f: _Fields) -> Cylinder:
    return Cylinder(center=f.xy("center"), radius=f.number("radius", positive=True),
                    height=f.number("height", 0.6, positive=True), albedo=f.number("albedo", 0.6))


def _box(f: _Fields) -> Box:
    return Box(center=f.xy("center"), size=f.xyz("size"),
               yaw=math.radians(f.number("yaw_deg", 0.0)), albedo=f.number("albedo", 0.6))


def _wall(f: _Fields) -> Wall:
    return Wall(start=f.xy("start"), end=f.xy("end"),
                height=f.number("height", 1.0, positive=True), albedo=f.number("albedo", 0.7))


_OBJECTS = {
    "cylinders": (_cylinder, {"center", "radius", "height", "albedo"}),
    "boxes": (_box, {"center", "size", "yaw_deg", "albedo"}),
    "walls": (_wall, {"start", "end", "height", "albedo"}),
}


def load_world(path: str | os.PathLike[str]) -> World:
    """Read a world file.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    World
        ``World.rig``, if given, is resolved relative to the file's folder.

    Raises
    ------
    WorldFileError
    """
    path = Path(path)
    text = read_yaml_text(path, error=WorldFileError, what="world file")
    world = loads_world(text, source=str(path))
    if world.rig is not None:
        world = replace(world, rig=str((path.parent / world.rig).resolve()))
    return world


def dump_world(world: World) -> str:
    """The world-file text of a world (``loads_world`` reads it back).

    Parameters
    ----------
    world : World

    Returns
    -------
    str
    """
    d: dict[str, Any] = {"format_version": 1, "floor": {"albedo": world.floor_albedo}}
    x, y, th = world.robot.start
    d["robot"] = {"start": [x, y, math.degrees(th)],
                  "footprint_radius_m": world.robot.footprint_radius_m,
                  "width_m": world.robot.width_m}
    if world.robot.length_m is not None:
        d["robot"]["length_m"] = world.robot.length_m
    if world.target is not None:
        t = world.target
        d["target"] = {"position": list(t.position), "radius": t.radius, "height": t.height,
                       "color": list(t.color)}
    d["cylinders"] = [{"center": list(c.center), "radius": c.radius, "height": c.height,
                       "albedo": c.albedo} for c in world.cylinders]
    d["boxes"] = [{"center": list(b.center), "size": list(b.size), "yaw_deg": math.degrees(b.yaw),
                   "albedo": b.albedo} for b in world.boxes]
    d["walls"] = [{"start": list(w.start), "end": list(w.end), "height": w.height,
                   "albedo": w.albedo} for w in world.walls]
    if world.reference_path:
        d["reference_path"] = [list(p) for p in world.reference_path]
    if world.rig is not None:
        d["rig"] = world.rig
    return yaml.safe_dump(d, sort_keys=False, default_flow_style=None)
