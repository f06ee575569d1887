"""Rendered data sets: seeded board poses, and ``lasercal render SPEC.yaml -o OUTDIR``.

A spec (YAML) names a rig, a board, a number of checkerboard views, a number of laser off/on
pairs on the board, and a world with a robot trajectory; :func:`render_dataset` renders all of
it with the committed defaults (:data:`lasercal.sim.render.config.DEFAULT_RENDER`) and writes PNG
images plus one truth file pair (``truth.json`` + ``truth.npz``) per folder. The layout and
the truth format are in ``docs/renderer.md``; :func:`load_dataset_truth` reads a folder's truth
back.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from numpy.typing import NDArray

from lasercal import __version__
from lasercal.camera import Camera
from lasercal.errors import ConfigError, InputImageError, WorldFileError
from lasercal.frames import Mount, T_world_robot, rotation_z
from lasercal.io.yaml_reader import load_yaml
from lasercal.laser_plane import LaserPlane
from lasercal.scene import Checkerboard, World
from lasercal.sim.render import RenderedView, Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, LaserSpec, RenderConfig

__all__ = [
    "DatasetSpec",
    "DatasetSummary",
    "load_dataset_spec",
    "load_dataset_truth",
    "random_board_poses",
    "render_dataset",
    "robot_poses",
]


def _rotation(rx: float, ry: float, rz: float) -> NDArray[np.float64]:
    cx, sx, cy, sy = np.cos(rx), np.sin(rx), np.cos(ry), np.sin(ry)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    return rotation_z(rz) @ Ry @ Rx


def random_board_poses(
    camera: Camera,
    board: Checkerboard,
    n_poses: int,
    *,
    distance_m: tuple[float, float] = (0.35, 0.6),
    max_tilt_deg: float = 30.0,
    max_spin_deg: float = 20.0,
    margin_px: float = 10.0,
    rng: int | np.random.Generator | None = None,
) -> list[NDArray[np.float64]]:
    """Random board poses ``T_cam_board`` with the whole board (and margin) inside the image.

    The board's centre is placed on the ray through a random pixel of the central part of the
    image at a random distance, tilted about its x and y axes and spun about its normal; poses
    whose board does not fit in the image are drawn again.

    Parameters
    ----------
    camera : Camera
    board : Checkerboard
    n_poses : int
    distance_m : (2,) floats
        Range of the board centre's distance from the camera, metres.
    max_tilt_deg, max_spin_deg : float
        Largest tilt out of the fronto-parallel pose and largest spin about the normal, degrees.
    margin_px : float
        The board's outline (with its white margin) stays this far inside the image.
    rng : int, Generator or None

    Returns
    -------
    list of (4, 4) float arrays
        Board frame B to camera frame C.

    Raises
    ------
    ValueError
        If no pose fits after many draws (board too large for the distances asked).
    """
    gen = np.random.default_rng(rng)
    x0, x1, y0, y1 = board.extent_board()
    gx, gy = np.meshgrid(np.linspace(x0, x1, 5), np.linspace(y0, y1, 5))
    outline = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2, 0.0])
    W, H = camera.width, camera.height
    poses: list[NDArray[np.float64]] = []
    for _ in range(200 * max(n_poses, 1)):
        if len(poses) == n_poses:
            return poses
        uv = gen.uniform([0.3 * W, 0.3 * H], [0.7 * W, 0.7 * H])
        ray = camera.rays(uv[None])[0]
        dist = gen.uniform(*distance_m)
        tilt = np.deg2rad(max_tilt_deg)
        R = _rotation(gen.uniform(-tilt, tilt), gen.uniform(-tilt, tilt),
                      np.deg2rad(gen.uniform(-max_spin_deg, max_spin_deg)))
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = dist * ray / np.linalg.norm(ray) - R @ centre
        p = outline @ R.T + T[:3, 3]
        if np.any(p[:, 2] <= 0.05):
            continue
        q, ok = camera.project_masked(p)
        inside = ok & (q[:, 0] > margin_px) & (q[:, 0] < W - 1 - margin_px) & (
            q[:, 1] > margin_px) & (q[:, 1] < H - 1 - margin_px)
        if np.all(inside):
            poses.append(T)
    if len(poses) < n_poses:
        raise ConfigError(f"random_board_poses: only {len(poses)} of {n_poses} poses fit in the "
                         "image; use a smaller board or larger distance_m")
    return poses


# --------------------------------------------------------------------------------------------
# The spec


@dataclass(frozen=True, eq=False)
class DatasetSpec:
    """What ``lasercal render`` renders (parsed from the spec YAML, see ``docs/renderer.md``).

    Attributes
    ----------
    camera : Camera
    laser : LaserSpec
    mount : Mount
    board : Checkerboard
    config : RenderConfig
    seed : int
    n_views, n_stripe_poses, n_frames : int
    view_distance_m, stripe_distance_m : (2,) floats
    view_max_tilt_deg, stripe_max_tilt_deg : float
    gray_views : bool
        Write the checkerboard views as 8-bit grey PNGs (the stripes and the sequence are RGB).
    world : World or None
    dt_s, speed_mps, turn_rate_rad_s : float
        The robot's trajectory: constant speed and turn rate from ``world.robot.start``.
    """

    camera: Camera
    laser: LaserSpec
    mount: Mount
    board: Checkerboard
    config: RenderConfig
    seed: int
    n_views: int = 20
    view_distance_m: tuple[float, float] = (0.35, 0.75)
    view_max_tilt_deg: float = 35.0
    gray_views: bool = True
    n_stripe_poses: int = 10
    stripe_distance_m: tuple[float, float] = (0.3, 0.6)
    stripe_max_tilt_deg: float = 25.0
    n_frames: int = 0
    world: World | None = None
    dt_s: float = 0.1
    speed_mps: float = 0.25
    turn_rate_rad_s: float = 0.0


class _Spec:
    """Typed access to a spec mapping with errors naming the file and key."""

    def __init__(self, data: Any, where: str, source: str) -> None:
        if not isinstance(data, dict):
            raise WorldFileError(f"{source}: '{where}' expected a mapping")
        self.data, self.where, self.source = data, where, source

    def error(self, key: str, problem: str) -> WorldFileError:
        return WorldFileError(f"{self.source}: {self.where}.{key} {problem}")

    def num(self, key: str, default: float | None = None) -> float:
        if key not in self.data:
            if default is None:
                raise self.error(key, "is missing")
            return default
        v = self.data[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise self.error(key, f"expected a finite number, got {v!r}")
        return float(v)

    def vec(self, key: str, n: int | None, default: tuple | None = None) -> tuple[float, ...]:
        if key not in self.data or self.data[key] is None:
            if default is None:
                raise self.error(key, "is missing")
            return default
        v = self.data[key]
        ok = isinstance(v, list) and all(isinstance(x, int | float) and not isinstance(x, bool)
                                         for x in v)
        if not ok or (n is not None and len(v) != n) or not np.all(np.isfinite(v)):
            raise self.error(key, f"expected {n or 'a list of'} finite numbers, got {v!r}")
        return tuple(float(x) for x in v)

    def pair(self, key: str, default: tuple[float, float]) -> tuple[float, float]:
        lo, hi = self.vec(key, 2, default)
        return lo, hi

    def sub(self, key: str) -> _Spec:
        return _Spec(self.data.get(key, {}), f"{self.where}.{key}".lstrip("."), self.source)

    def unknown(self, allowed: set[str]) -> None:
        extra = set(self.data) - allowed
        if extra:
            raise self.error(sorted(extra)[0], f"is not a known key (known: {sorted(allowed)})")


def _spec_camera(c: _Spec) -> Camera:
    c.unknown({"width", "height", "fx", "fy", "cx", "cy", "dist", "name"})
    w, h = int(c.num("width")), int(c.num("height"))
    K = np.array([[c.num("fx"), 0, c.num("cx", (w - 1) / 2)], [0, c.num("fy", c.num("fx")),
                  c.num("cy", (h - 1) / 2)], [0, 0, 1]])
    try:
        return Camera(K=K, dist=np.array(c.vec("dist", None, (0.0,) * 5)), width=w, height=h,
                      name=str(c.data.get("name", "rendered")))
    except ValueError as err:
        raise c.error("fx", str(err)) from None


def _spec_laser(c: _Spec) -> LaserSpec:
    c.unknown({"tilt_deg", "baseline_m", "roll_deg", "fan_deg", "power", "thickness_m",
               "divergence_rad", "color_rgb", "origin_cam", "direction_cam"})
    plane = LaserPlane.from_tilt_baseline(np.deg2rad(c.num("tilt_deg")), c.num("baseline_m"),
                                          np.deg2rad(c.num("roll_deg", 0.0)))
    kw: dict[str, Any] = {k: c.num(k) for k in ("fan_deg", "power", "thickness_m",
                                                "divergence_rad") if k in c.data}
    if "color_rgb" in c.data:
        kw["color_rgb"] = c.vec("color_rgb", 3)
    for k in ("origin_cam", "direction_cam"):
        if c.data.get(k) is not None:
            kw[k] = np.array(c.vec(k, 3))
    try:
        return LaserSpec(plane=plane, **kw)
    except ValueError as err:
        raise c.error("tilt_deg", str(err)) from None


def _spec_config(c: _Spec) -> RenderConfig:
    names = {f.name for f in fields(RenderConfig)}
    c.unknown(names)
    kw: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in c.data.items()}
    try:
        return replace(DEFAULT_RENDER, **kw)
    except (ValueError, TypeError) as err:
        raise WorldFileError(f"{c.source}: render: {err}") from None


def _spec_world(seq: _Spec, base: Path) -> World | None:
    from lasercal.io.worldfile import load_world, loads_world

    w = seq.data.get("world")
    if w is None:
        return None
    if isinstance(w, str):
        return load_world(base / w)
    return loads_world(yaml.safe_dump(w), source=f"{seq.source}: sequence.world")


def load_dataset_spec(path: str | os.PathLike[str]) -> DatasetSpec:
    """Read a data-set spec (YAML).

    Parameters
    ----------
    path : path-like

    Returns
    -------
    DatasetSpec

    Raises
    ------
    WorldFileError
        If the file is missing, not YAML or refused by :mod:`lasercal.io.yaml_reader` (anchors,
        size, depth), or a key is missing, unknown or malformed; the message names the file and
        the key.
    """
    path = Path(path)
    data = load_yaml(path, error=WorldFileError, what="spec")
    top = _Spec(data, "", str(path))
    top.unknown({"format_version", "seed", "camera", "laser", "mount", "board", "render",
                 "checkerboard", "stripes", "sequence"})
    m, b = top.sub("mount"), top.sub("board")
    m.unknown({"height_m", "x_m", "y_m", "pitch_deg"})
    b.unknown({"cols", "rows", "square_m", "margin_m", "black", "white"})
    cb, st, sq = top.sub("checkerboard"), top.sub("stripes"), top.sub("sequence")
    cb.unknown({"n_views", "distance_m", "max_tilt_deg", "gray"})
    st.unknown({"n_poses", "distance_m", "max_tilt_deg"})
    sq.unknown({"n_frames", "dt_s", "speed_mps", "turn_rate_deg_s", "world"})
    world = _spec_world(sq, path.parent)
    n_frames = int(sq.num("n_frames", 30.0 if world is not None else 0.0))
    if n_frames and world is None:
        raise sq.error("world", "is missing (a sequence needs a world)")
    return DatasetSpec(
        camera=_spec_camera(top.sub("camera")), laser=_spec_laser(top.sub("laser")),
        mount=Mount(height_m=m.num("height_m", 0.25), x_m=m.num("x_m", 0.0),
                    y_m=m.num("y_m", 0.0), pitch_rad=np.deg2rad(m.num("pitch_deg", 0.0))),
        board=Checkerboard(cols=int(b.num("cols", 9)), rows=int(b.num("rows", 6)),
                           square_m=b.num("square_m", 0.025), margin_m=b.num("margin_m", 0.02),
                           black=b.num("black", 0.05), white=b.num("white", 0.85)),
        config=_spec_config(top.sub("render")), seed=int(top.num("seed")),
        n_views=int(cb.num("n_views", 20)), view_distance_m=cb.pair("distance_m", (0.35, 0.75)),
        view_max_tilt_deg=cb.num("max_tilt_deg", 35.0), gray_views=bool(cb.data.get("gray", True)),
        n_stripe_poses=int(st.num("n_poses", 10)),
        stripe_distance_m=st.pair("distance_m", (0.3, 0.6)),
        stripe_max_tilt_deg=st.num("max_tilt_deg", 25.0), n_frames=n_frames, world=world,
        dt_s=sq.num("dt_s", 0.1), speed_mps=sq.num("speed_mps", 0.25),
        turn_rate_rad_s=np.deg2rad(sq.num("turn_rate_deg_s", 0.0)))


# --------------------------------------------------------------------------------------------
# Rendering a data set


@dataclass(frozen=True)
class DatasetSummary:
    """What :func:`render_dataset` wrote."""

    out: Path
    n_views: int
    n_stripe_pairs: int
    n_frames: int
    files: tuple[str, ...] = field(default=())
    bytes_written: int = 0


def _seeds(spec: DatasetSpec) -> dict[str, NDArray[np.uint32 | np.uint64]]:
    """Independent seed streams, so that rendering a subset reproduces the full set."""
    names = ("view_poses", "view_noise", "stripe_poses", "stripe_noise", "frame_noise")
    kids = np.random.SeedSequence(spec.seed).spawn(len(names))
    sizes = (1, max(spec.n_views, 1), 1, 2 * max(spec.n_stripe_poses, 1), max(spec.n_frames, 1))
    return {n: k.generate_state(s) for n, k, s in zip(names, kids, sizes, strict=True)}


def _stripe_board_poses(spec: DatasetSpec, rng: np.random.Generator) -> list[NDArray[np.float64]]:
    """Board poses for laser off/on pairs: the sheet crosses the board's inner corners.

    Parameters
    ----------
    spec : DatasetSpec
    rng : Generator

    Returns
    -------
    list of (4, 4) float arrays
    """
    poses: list[NDArray[np.float64]] = []
    corners = spec.board.corners_board()
    for _ in range(400):
        for T in random_board_poses(spec.camera, spec.board, 8,
                                    distance_m=spec.stripe_distance_m,
                                    max_tilt_deg=spec.stripe_max_tilt_deg, rng=rng):
            s = spec.laser.plane.signed_distance(corners @ T[:3, :3].T + T[:3, 3])
            if s.min() < -0.01 and s.max() > 0.01 and len(poses) < spec.n_stripe_poses:
                poses.append(T)
        if len(poses) == spec.n_stripe_poses:
            return poses
    raise WorldFileError("stripes: the laser sheet misses the board at the poses asked; "
                         "widen stripes.distance_m or stripes.max_tilt_deg")


def robot_poses(spec: DatasetSpec) -> NDArray[np.float64]:
    """``(n_frames, 3)`` robot poses ``x, y, theta`` (constant speed and turn rate).

    Parameters
    ----------
    spec : DatasetSpec

    Returns
    -------
    (N, 3) float array
    """
    x, y, th = spec.world.robot.start if spec.world is not None else (0.0, 0.0, 0.0)
    out = np.zeros((spec.n_frames, 3))
    for i in range(spec.n_frames):
        out[i] = (x, y, th)
        th_mid = th + 0.5 * spec.turn_rate_rad_s * spec.dt_s
        x += spec.speed_mps * spec.dt_s * np.cos(th_mid)
        y += spec.speed_mps * spec.dt_s * np.sin(th_mid)
        th += spec.turn_rate_rad_s * spec.dt_s
    return out


def _depth_png(depth_m: NDArray) -> NDArray[np.uint8]:
    mm = np.where(np.isfinite(depth_m), np.clip(np.round(depth_m * 1000.0), 1, 65535), 0)
    ok, buf = cv2.imencode(".png", mm.astype(np.uint16))
    assert ok
    return buf.ravel()


def _write_png(path: Path, image: NDArray) -> None:
    img = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(path), img, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise OSError(f"{path}: cannot write the image")


def _rig_truth(spec: DatasetSpec) -> dict[str, Any]:
    cam, las = spec.camera, spec.laser
    return {
        "format_version": 1, "lasercal_version": __version__, "seed": spec.seed,
        "camera": {"width": cam.width, "height": cam.height, "K": cam.K.tolist(),
                   "dist": cam.dist.tolist()},
        "sensor_tilt_deg": list(spec.config.sensor_tilt_deg),
        "ripple": {"amplitude_px": spec.config.ripple_px, "period": spec.config.ripple_period},
        "laser_plane": {"normal": las.plane.n.tolist(), "offset_m": las.plane.k,
                        "tilt_deg": float(np.rad2deg(las.plane.tilt)),
                        "baseline_m": las.plane.baseline,
                        "roll_deg": float(np.rad2deg(las.plane.roll))},
        "laser": {"origin_cam": np.asarray(las.origin_cam).tolist(),
                  "direction_cam": np.asarray(las.direction_cam).tolist(), "fan_deg": las.fan_deg,
                  "thickness_m": las.thickness_m, "divergence_rad": las.divergence_rad,
                  "power": las.power, "color_rgb": list(las.color_rgb)},
        "mount": asdict(spec.mount), "board": asdict(spec.board),
        "render_config": {k: list(v) if isinstance(v, tuple) else v
                          for k, v in asdict(spec.config).items()},
    }


def _save_truth(folder: Path, meta: dict[str, Any], arrays: dict[str, NDArray]) -> None:
    (folder / "truth.json").write_text(json.dumps(meta, indent=1) + "\n", encoding="utf-8")
    np.savez_compressed(folder / "truth.npz", allow_pickle=False, **arrays)  # numeric arrays only


def _view_arrays(views: list[RenderedView], index_name: str) -> dict[str, NDArray]:
    """Stack the truth of several views; stripe centres concatenated with a view index."""
    a: dict[str, NDArray] = {}
    n_s = [len(v.stripe_uv_true) for v in views]
    a["stripe_uv"] = np.concatenate([v.stripe_uv_true for v in views]).reshape(-1, 2)
    a["stripe_p_cam"] = np.concatenate([v.stripe_p_cam_true for v in views]).reshape(-1, 3)
    a[f"stripe_{index_name}"] = np.repeat(np.arange(len(views)), n_s)
    a["lit"] = np.stack([np.packbits(v.lit, axis=1) for v in views])
    for i, v in enumerate(views):
        a[f"depth_png_{i:03d}"] = _depth_png(v.depth_m)
    return a


def _render_views(spec: DatasetSpec, renderer: Renderer, out: Path, seeds: dict,
                  only: Iterable[int] | None, tick: Callable[[], None]) -> list[str]:
    folder = out / "checkerboard"
    folder.mkdir(parents=True, exist_ok=True)
    poses = random_board_poses(spec.camera, spec.board, spec.n_views,
                               distance_m=spec.view_distance_m,
                               max_tilt_deg=spec.view_max_tilt_deg,
                               rng=int(seeds["view_poses"][0]))
    idx = list(range(spec.n_views)) if only is None else list(only)
    views, files = [], []
    for i in idx:
        v = renderer.board_view(None, spec.board, poses[i], rng=int(seeds["view_noise"][i]))
        name = f"view_{i:02d}.png"
        img = cv2.cvtColor(v.image, cv2.COLOR_RGB2GRAY) if spec.gray_views else v.image
        _write_png(folder / name, img)
        views.append(v)
        files.append(name)
        tick()
    meta = {**_rig_truth(spec), "files": files, "index": idx}
    arrays = {**_board_arrays(poses, idx, views),
              **{f"depth_png_{j:03d}": _depth_png(v.depth_m) for j, v in enumerate(views)}}
    _save_truth(folder, meta, arrays)
    return [f"checkerboard/{f}" for f in files]


def _board_arrays(poses: list[NDArray[np.float64]], idx: list[int], views: list[RenderedView]
                  ) -> dict[str, NDArray]:
    return {"T_cam_board": np.stack([poses[i] for i in idx]),
            "corners_uv": np.stack([np.asarray(v.corners_uv_true) for v in views]),
            "corners_in_image": np.stack([np.asarray(v.corners_in_image) for v in views])}


def _render_stripes(spec: DatasetSpec, renderer: Renderer, out: Path, seeds: dict,
                    only: Iterable[int] | None, tick: Callable[[], None]) -> list[str]:
    folder = out / "stripes"
    folder.mkdir(parents=True, exist_ok=True)
    poses = _stripe_board_poses(spec, np.random.default_rng(int(seeds["stripe_poses"][0])))
    idx = list(range(spec.n_stripe_poses)) if only is None else list(only)
    views, files = [], []
    for i in idx:
        off = renderer.board_view(spec.laser.off(), spec.board, poses[i],
                                  rng=int(seeds["stripe_noise"][2 * i]))
        on = renderer.board_view(spec.laser, spec.board, poses[i],
                                 rng=int(seeds["stripe_noise"][2 * i + 1]))
        for tag, v in (("off", off), ("on", on)):
            _write_png(folder / f"pose_{i:02d}_{tag}.png", v.image)
            files.append(f"pose_{i:02d}_{tag}.png")
        views.append(on)
        tick()
    meta = {**_rig_truth(spec), "files": files, "index": idx}
    arrays = {**_board_arrays(poses, idx, views), **_view_arrays(views, "pose")}
    _save_truth(folder, meta, arrays)
    return [f"stripes/{f}" for f in files]


def _render_sequence(spec: DatasetSpec, renderer: Renderer, out: Path, seeds: dict,
                     only: Iterable[int] | None, tick: Callable[[], None]) -> list[str]:
    from lasercal.io.poses import Poses, write_poses
    from lasercal.io.worldfile import dump_world

    assert spec.world is not None
    folder = out / "sequence"
    folder.mkdir(parents=True, exist_ok=True)
    xyt = robot_poses(spec)
    idx = list(range(spec.n_frames)) if only is None else list(only)
    views, files, Ts = [], [], []
    for i in idx:
        T = T_world_robot(*xyt[i]) @ spec.mount.T_robot_cam
        v = renderer.world_view(spec.laser, spec.world, T, rng=int(seeds["frame_noise"][i]))
        _write_png(folder / f"frame_{i:03d}.png", v.image)
        files.append(f"frame_{i:03d}.png")
        views.append(v)
        Ts.append(T)
        tick()
    n = len(xyt)
    t = np.arange(n, dtype=np.float64) * spec.dt_s
    write_poses(folder / "poses.csv", Poses(frame=np.arange(n), t=t, x=xyt[:, 0], y=xyt[:, 1],
                                            theta=xyt[:, 2]))
    (folder / "world.yaml").write_text(dump_world(spec.world), encoding="utf-8")
    meta = {**_rig_truth(spec), "files": files, "index": idx,
            "surface_names": list(views[0].surface_names) if views else []}
    arrays = {"T_world_cam": np.stack(Ts), **_view_arrays(views, "frame"),
              "shadow": np.stack([np.packbits(v.shadow, axis=1) for v in views])}
    for j, v in enumerate(views):
        ok, buf = cv2.imencode(".png", (v.surface_id + 1).astype(np.uint8))
        arrays[f"surface_png_{j:03d}"] = buf.ravel()
    _save_truth(folder, meta, arrays)
    return [f"sequence/{f}" for f in files] + ["sequence/poses.csv", "sequence/world.yaml"]


def render_dataset(
    spec: DatasetSpec | str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    only: dict[str, Iterable[int]] | None = None,
    on_image: Callable[[], None] | None = None,
) -> DatasetSummary:
    """Render a data set: checkerboard views, laser off/on pairs, a robot's image sequence.

    Deterministic for a given spec (``seed``): every image has its own seed, so rendering a
    subset (``only``) gives the same images and truth as the full run.

    Parameters
    ----------
    spec : DatasetSpec or path of the spec YAML
    out : path-like
        Output folder (created); see ``docs/renderer.md`` for the layout. Files are written in
        place: for a folder replaced as a whole or not at all (what ``lasercal render`` does),
        pass the folder :func:`lasercal.io.outdir.output_folder` yields.
    only : dict, optional
        ``{"checkerboard": [...], "stripes": [...], "sequence": [...]}`` indices to render;
        a missing key renders nothing of that part. None renders everything.
    on_image : callable, optional
        Called after each image (or off/on pair), for progress bars.

    Returns
    -------
    DatasetSummary

    Raises
    ------
    WorldFileError
        If the spec is malformed, or the sheet misses every board pose.
    """
    if not isinstance(spec, DatasetSpec):
        spec = load_dataset_spec(spec)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tick = on_image or (lambda: None)
    seeds = _seeds(spec)
    renderer = Renderer(spec.camera, config=spec.config)
    files: list[str] = []
    parts = (("checkerboard", spec.n_views, _render_views),
             ("stripes", spec.n_stripe_poses, _render_stripes),
             ("sequence", spec.n_frames, _render_sequence))
    counts = {}
    for name, n, fn in parts:
        sel = None if only is None else only.get(name, [])
        if n and (sel is None or list(sel)):
            files += fn(spec, renderer, out, seeds, sel, tick)
        counts[name] = n if sel is None else len(list(sel))
    _write_rig(out / "rig.yaml", spec)
    size = sum((out / f).stat().st_size for f in files) + sum(
        p.stat().st_size for p in out.glob("*/truth.*"))
    return DatasetSummary(out=out, n_views=counts["checkerboard"],
                          n_stripe_pairs=counts["stripes"], n_frames=counts["sequence"],
                          files=tuple(files), bytes_written=int(size))


def _write_rig(path: Path, spec: DatasetSpec) -> None:
    from lasercal.io import rigfile
    from lasercal.rig import Rig

    rig = Rig(camera=spec.camera, laser=spec.laser.plane, mount=spec.mount,
              provenance={"tool": f"lasercal {__version__} render (ground truth)",
                          "seed": spec.seed,
                          "note": "true rig of a rendered data set; the images also carry a "
                                  f"radial ripple of {spec.config.ripple_px} px (period "
                                  f"{spec.config.ripple_period}) and a sensor tilt of "
                                  f"{list(spec.config.sensor_tilt_deg)} deg that this camera "
                                  "model cannot represent"})
    rigfile.save_rig(path, rig)


def load_dataset_truth(folder: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a rendered folder's truth: ``truth.json`` merged with decoded ``truth.npz`` arrays.

    Depth maps come back as ``depth_m`` (n, H, W) float32 (inf where nothing), lit and shadow
    masks as (n, H, W) bool, surface ids (sequence) as ``surface_id`` (n, H, W) int16.

    Parameters
    ----------
    folder : path-like
        ``OUTDIR/checkerboard``, ``OUTDIR/stripes`` or ``OUTDIR/sequence``.

    Returns
    -------
    dict

    Raises
    ------
    FileNotFoundError
        If the folder has no truth files.
    InputImageError
        If a depth or surface map in ``truth.npz`` is not a PNG image.
    """
    folder = Path(folder)
    meta = json.loads((folder / "truth.json").read_text())
    W = meta["camera"]["width"]
    with np.load(folder / "truth.npz") as z:
        arrays = {k: z[k] for k in z.files}
    depth_keys = sorted(k for k in arrays if k.startswith("depth_png_"))
    depth = [_decode_png(folder, k, arrays.pop(k)).astype(np.float32) / 1000.0
             for k in depth_keys]
    if depth:
        d = np.stack(depth)
        d[d == 0] = np.inf
        meta["depth_m"] = d
    surf_keys = sorted(k for k in arrays if k.startswith("surface_png_"))
    if surf_keys:
        meta["surface_id"] = np.stack([_decode_png(folder, k, arrays.pop(k)).astype(np.int16) - 1
                                       for k in surf_keys])
    for k in ("lit", "shadow"):
        if k in arrays:
            arrays[k] = np.unpackbits(arrays[k], axis=2, count=W).astype(bool)
    meta.update(arrays)
    return meta


def _decode_png(folder: Path, key: str, buf: NDArray[np.uint8]) -> NDArray:
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputImageError(f"{folder / 'truth.npz'}: {key} is not a PNG image; render the "
                              "folder again")
    return np.asarray(img)
