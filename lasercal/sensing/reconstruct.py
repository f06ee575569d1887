"""The pipeline behind ``lasercal reconstruct``: frames -> stripe -> points -> local maps -> map.

Each frame goes through :class:`lasercal.sensing.pipeline.FramePipeline` (stripe, laser-off twin
subtracted where one is given; triangulation; local map), the path ``lasercal navigate`` and the
simulator share. Over all frames (:func:`reconstruct`): every point in the camera frame with its
pixel, frame index and ``sigma_z``; each frame's robot-frame points moved into the world with its
robot pose and fused (:class:`lasercal.io.pointcloud.VoxelMap`, then
:func:`lasercal.io.pointcloud.remove_outliers`); and a 2-D occupancy grid from the per-column
scans (:class:`lasercal.sensing.occupancy.OccupancyAccumulator`). :func:`write_reconstruction`
writes the folder.

Memory does not grow with the number of frames when the run streams into a folder
(``reconstruct(..., out_dir=...)``: :class:`ReconstructionWriter` appends each frame's points to
``points.ply`` and its record to ``frames.jsonl`` as it finishes); the fused map, the grid and the
robot's path are bounded by the scene, and only the local map with the most obstacles is kept.
Without ``out_dir`` the points and records are kept in memory instead (a notebook's few hundred
frames), and :func:`write_reconstruction` writes them.

Without poses every frame gets the identity pose: the frames are taken as views from one place
(a static sensor), so the fused map and occupancy grid overlay them in the robot frame.
"""

from __future__ import annotations

import json
import os
import time
import warnings
from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Literal, NamedTuple, TextIO

import numpy as np
from numpy.typing import NDArray

from lasercal.errors import ConfigError, LasercalError, LasercalWarning
from lasercal.frames import T_world_robot
from lasercal.io.atomic import atomic_path
from lasercal.io.pointcloud import FusionConfig, PointsPlyWriter, VoxelMap, remove_outliers
from lasercal.io.poses import Poses
from lasercal.rig import Rig
from lasercal.sensing.image_header import ImageLimits
from lasercal.sensing.localmap import FrameMap, LocalMapConfig, Obstacle
from lasercal.sensing.occupancy import OccupancyAccumulator, OccupancyConfig, OccupancyGrid
from lasercal.sensing.pipeline import FramePipeline, FrameResult, PointCollector, stripe_config
from lasercal.sensing.stripe.color import ColorChoice, score_color
from lasercal.sensing.triangulate import Triangulated

if TYPE_CHECKING:
    from lasercal.sensing.images import ImagePlan

__all__ = ["FrameInput", "FrameRecord", "PoseTrail", "ReconstructConfig", "Reconstruction",
           "ReconstructionWriter", "iter_frames", "reconstruct", "write_reconstruction"]

_Pose = tuple[float, float, float]


@dataclass(frozen=True)
class ReconstructConfig:
    """Tunables of :func:`reconstruct`.

    Attributes
    ----------
    preset : {"default", "fast", "paper", "steger"}
        Stripe detector preset (``lasercal.sensing.stripe.StripeConfig.preset``).
    orientation : {"auto", "horizontal", "vertical"} or None
        Stripe orientation; None: the preset's
        (:func:`lasercal.sensing.pipeline.stripe_config`).
    color : {"auto", "red", "green", "blue", "white"}
        The laser's colour (:class:`lasercal.sensing.pipeline.FramePipeline`).
    localmap : LocalMapConfig
    occupancy : OccupancyConfig
    voxel_m, nb_neighbors, std_ratio : float, int, float
        Fused map: voxel size and statistical outlier removal
        (:class:`lasercal.io.pointcloud.FusionConfig`).
    crop_to_plane : bool
        Search for the stripe only in the image rectangle where the laser sheet can appear
        (:func:`lasercal.sensing.triangulate.plane_region`): the same points, in about half the
        time.
    """

    preset: str = "default"
    orientation: str | None = None
    color: str = "auto"
    localmap: LocalMapConfig = field(default_factory=LocalMapConfig)
    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    voxel_m: float = 0.01
    nb_neighbors: int = 20
    std_ratio: float = 2.0
    crop_to_plane: bool = True

    def __post_init__(self) -> None:
        stripe_config(self.preset, self.orientation)  # refuses an unknown preset or orientation
        if self.color != "auto":
            score_color(self.color)


@dataclass(frozen=True, eq=False)
class FrameInput:
    """One input frame: its name, laser-on image, optional laser-off twin, or why it failed.

    ``time_s`` is when it was captured (seconds, any fixed origin): a live source's arrival
    time, a bag's header stamp; None for files and videos, whose frames are ``1 / fps`` apart.
    """

    name: str
    image: NDArray[np.uint8] | None
    off: NDArray[np.uint8] | None = None
    error: str | None = None
    time_s: float | None = None


@dataclass(frozen=True)
class FrameRecord:
    """What ``frames.jsonl`` says about one frame.

    Attributes
    ----------
    index : int
        Frame index (input order, skipped frames included: the pose file's ``frame``).
    file : str
    n_points : int
        Valid 3-D points.
    obstacles : tuple of Obstacle
    free_range_m : float
    n_no_return : int
        Scan columns without any return.
    time_s : float
        Detection + triangulation + local map (decoding excluded).
    pose : (x, y, theta) or None
        The robot pose used for fusion (None: no pose for this frame).
    error : str or None
        Why the frame was skipped.
    """

    index: int
    file: str
    n_points: int = 0
    obstacles: tuple[Obstacle, ...] = ()
    free_range_m: float = float("inf")
    n_no_return: int = 0
    time_s: float = 0.0
    pose: tuple[float, float, float] | None = None
    error: str | None = None

    def to_json(self) -> dict[str, Any]:
        """JSON-able dictionary (one line of ``frames.jsonl``)."""
        return {"frame": self.index, "file": self.file, "n_points": self.n_points,
                "obstacles": [o.to_dict() for o in self.obstacles],
                "free_range_m": _finite_or_none(self.free_range_m),
                "n_no_return": self.n_no_return, "time_ms": round(1e3 * self.time_s, 4),
                "pose": None if self.pose is None else list(self.pose),
                "skipped": self.error is not None, "error": self.error}


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


class PoseTrail:
    """The robot's path for a plot, in memory bounded however long the run.

    Every pose is kept until ``capacity`` are held; then every other one is dropped and only
    every second pose after is kept, and so on (every ``2**j``-th pose of the run), so the trail
    stays at most ``capacity`` poses spread evenly over the run, plus the latest pose. Each pose
    may carry a label (the decision taken there, for colouring).

    Parameters
    ----------
    capacity : int
        Poses kept at most (besides the latest), at least 2.

    Examples
    --------
    >>> trail = PoseTrail(capacity=4)
    >>> for i in range(10):
    ...     trail.add((float(i), 0.0, 0.0))
    >>> trail.poses()[:, 0].tolist()
    [0.0, 4.0, 8.0, 9.0]
    """

    def __init__(self, capacity: int = 4096) -> None:
        if capacity < 2:
            raise ConfigError(f"capacity: expected at least 2 poses, got {capacity}")
        self._kept = np.empty((capacity, 3))
        self._labels: list[str] = []
        self._stride = 1
        self._seen = 0
        self._last: tuple[NDArray[np.float64], str] | None = None
        self._last_kept = False

    def add(self, pose: Iterable[float], label: str = "") -> None:
        """Add the next pose ``(x, y, theta)``, metres and radians, with an optional label."""
        self._last = (np.asarray(tuple(pose), dtype=np.float64), label)
        i, self._seen = self._seen, self._seen + 1
        self._last_kept = False
        if i % self._stride:
            return
        n = len(self._labels)
        if n == len(self._kept):
            self._kept[:(n + 1) // 2] = self._kept[0:n:2].copy()
            self._labels = self._labels[::2]
            self._stride *= 2
            if i % self._stride:
                return
        self._kept[len(self._labels)] = self._last[0]
        self._labels.append(label)
        self._last_kept = True

    def poses(self) -> NDArray[np.float64]:
        """The trail, (K, 3) ``(x, y, theta)`` in order, the latest pose last."""
        kept = self._kept[:len(self._labels)]
        if self._last is None or self._last_kept:
            return kept.copy()
        return np.vstack([kept, self._last[0]])

    def labels(self) -> tuple[str, ...]:
        """The label of each pose of :meth:`poses`."""
        if self._last is None or self._last_kept:
            return tuple(self._labels)
        return (*self._labels, self._last[1])


class _Kept(NamedTuple):
    """What a run without ``out_dir`` keeps in memory."""

    frames: tuple[FrameRecord, ...]
    p_cam: NDArray[np.float64]
    uv: NDArray[np.float64]
    frame: NDArray[np.int32]
    sigma_z: NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Reconstruction:
    """Everything :func:`reconstruct` found.

    Attributes
    ----------
    n_frames, n_skipped, n_points, n_obstacles : int
        Input frames (skipped ones included), frames that could not be read, valid stripe
        points and obstacles of all frames.
    time_s : float
        Detection + triangulation + local map, summed over the frames read.
    first_error : str or None
        Why the first skipped frame was skipped.
    occupancy : OccupancyGrid
    best_map : FrameMap or None
        The local map of the frame with the most obstacles (the bird's-eye plot); only this one
        is kept.
    path : (K, 3) float array
        The robot poses of the frames with one (:class:`PoseTrail`: every pose up to 4096
        frames, evenly thinned beyond).
    poses_used : bool
        False when every frame got the identity pose.
    laser_color : ColorChoice or None
        The laser colour the stripe was detected as, and why (None: no frame was read).
    map_voxels : (M, 3) float array, world frame
        The fused map before outlier removal: the centroid of every voxel holding points.
    fusion : FusionConfig
    out_dir : Path or None
        The folder ``points.ply`` and ``frames.jsonl`` were streamed into; None: they are held
        here (:attr:`frames`, :attr:`p_cam`, ...).
    """

    n_frames: int
    n_skipped: int
    n_points: int
    n_obstacles: int
    time_s: float
    first_error: str | None
    occupancy: OccupancyGrid
    best_map: FrameMap | None
    path: NDArray[np.float64]
    poses_used: bool
    laser_color: ColorChoice | None
    map_voxels: NDArray[np.float64]
    fusion: FusionConfig = field(default_factory=FusionConfig)
    out_dir: Path | None = None
    _kept: _Kept | None = field(default=None, repr=False)

    @cached_property
    def map_points(self) -> NDArray[np.float64]:
        """The fused map, world frame, (M', 3): the voxel centroids without the outliers (open3d).

        Computed on first use, so that reconstructing imports no open3d.
        """
        return remove_outliers(self.map_voxels, config=self.fusion)

    @property
    def frames(self) -> tuple[FrameRecord, ...]:
        """Every input frame's record, skipped ones included (a run without ``out_dir``)."""
        return self._held().frames

    @property
    def p_cam(self) -> NDArray[np.float64]:
        """(N, 3) valid stripe points, metres, frame C (a run without ``out_dir``)."""
        return self._held().p_cam

    @property
    def uv(self) -> NDArray[np.float64]:
        """(N, 2) their pixels (a run without ``out_dir``)."""
        return self._held().uv

    @property
    def frame(self) -> NDArray[np.int32]:
        """(N,) their frame indices (a run without ``out_dir``)."""
        return self._held().frame

    @property
    def sigma_z(self) -> NDArray[np.float64]:
        """(N,) their depth standard deviations, metres (a run without ``out_dir``)."""
        return self._held().sigma_z

    def _held(self) -> _Kept:
        if self._kept is None:
            raise ConfigError(f"reconstruction: the points and frame records were streamed to "
                              f"{self.out_dir} (points.ply, frames.jsonl); read them from there "
                              "(lasercal.io.pointcloud.read_points_ply), or reconstruct without "
                              "out_dir to keep them in memory")
        return self._kept

    def summary(self) -> dict[str, Any]:
        """JSON-able summary of the run."""
        done = self.n_frames - self.n_skipped
        return {"frames": self.n_frames, "skipped": self.n_skipped, "points": self.n_points,
                "map_points": len(self.map_points), "obstacles": self.n_obstacles,
                "mean_time_ms": 1e3 * self.time_s / done if done else None,
                "poses": self.poses_used,
                "laser_color": None if self.laser_color is None else self.laser_color.to_json()}


class ReconstructionWriter:
    """``points.ply`` and ``frames.jsonl`` of a run, appended frame by frame.

    Both files are written beside their final names and renamed into place by :meth:`close`
    (or at the end of a ``with`` block); an exception inside the block removes them, so an
    interrupted run leaves no partial file. ``points.ply`` is byte-identical to
    :func:`lasercal.io.pointcloud.write_points_ply`'s for the same points, ``frames.jsonl`` to
    what :func:`write_reconstruction` writes from memory.

    Parameters
    ----------
    out_dir : path-like
        Created if missing.

    Raises
    ------
    LasercalError
        If the folder cannot be created or written.
    """

    def __init__(self, out_dir: str | os.PathLike[str]) -> None:
        self.out_dir = _make_folder(out_dir)
        self._stack = ExitStack()
        try:
            self._points = self._stack.enter_context(PointsPlyWriter(self.out_dir / "points.ply"))
            tmp = self._stack.enter_context(atomic_path(self.out_dir / "frames.jsonl"))
            self._lines: TextIO = self._stack.enter_context(open(tmp, "w", encoding="utf-8"))
        except OSError as err:
            self._stack.close()
            raise LasercalError(f"{self.out_dir}: cannot write ({err.strerror})") from err

    def add_frame(self, record: FrameRecord, tri: Triangulated | None) -> None:
        """Append one frame: its valid points (None: a skipped frame) and its record."""
        if tri is not None:
            ok = tri.valid
            self._points.add(tri.p_cam[ok], tri.uv[ok],
                             np.full(int(ok.sum()), tri.frame, np.int32), tri.sigma_z[ok])
        self._lines.write(json.dumps(record.to_json()) + "\n")

    def close(self) -> None:
        """Finish both files: they are in place, whole."""
        self._stack.close()

    def __enter__(self) -> ReconstructionWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, err: BaseException | None,
                 tb: TracebackType | None) -> None:
        if kind is None:
            self.close()
        else:
            self._stack.__exit__(kind, err, tb)


class _MemorySink:
    """Keeps what :class:`ReconstructionWriter` would write (a run without ``out_dir``)."""

    def __init__(self) -> None:
        self.records: list[FrameRecord] = []
        self.points = PointCollector()

    def add_frame(self, record: FrameRecord, tri: Triangulated | None) -> None:
        self.records.append(record)
        if tri is not None:
            self.points.add(tri)

    def kept(self) -> _Kept:
        return _Kept(tuple(self.records), *self.points.arrays())

    def __enter__(self) -> _MemorySink:
        return self

    def __exit__(self, *exc: object) -> None:
        return None


def _make_folder(out_dir: str | os.PathLike[str]) -> Path:
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise LasercalError(f"{out}: cannot create the output folder ({err.strerror})") from err
    return out


def iter_frames(inputs: ImagePlan | Iterable[str | os.PathLike[str]], *,
                twin: tuple[str, str] | Literal["auto"] | None = "auto",
                limits: ImageLimits | None = None, prefetch: int = 3) -> Iterator[FrameInput]:
    """Frames of the command's inputs: files, folders, globs or videos, laser-off twins paired.

    Parameters
    ----------
    inputs : ImagePlan or iterable of path-likes
        A plan from :func:`lasercal.sensing.images.plan_images` (its pairing is what the caller
        reports), or the inputs themselves, planned here with ``twin``.
    twin : "auto", (on_suffix, off_suffix) or None
        ``"auto"``: the convention of :data:`lasercal.sensing.images.TWIN_CONVENTIONS` that
        pairs files (``NAME_on``/``NAME_off`` or ``NAME-b``/``NAME-a``); given suffixes: those;
        None: no pairing. A pair is one frame with laser-off subtraction; an off frame without
        its on frame is skipped, and a frame without a twin while others have one is used
        without subtraction, each with a warning. Leave it at ``"auto"`` with a plan.
    limits : ImageLimits, optional
        Largest frame decoded (default 50 Mpx, 20000 px a side), checked from the file header.
    prefetch : int
        Frames decoded ahead on a thread while the caller processes the previous ones
        (:func:`lasercal.sensing.images.prefetch`); 0: decode inline.

    Yields
    ------
    FrameInput
        Unreadable frames have ``image=None`` and ``error`` set (a warning names them).

    Raises
    ------
    InputImageError
        When an input matches nothing.
    ConfigError
        When the twins cannot be paired (:func:`lasercal.sensing.images.plan_images`).
    """
    from lasercal.sensing import images

    frames = (FrameInput(item.name, item.image, item.off, item.error)
              for item in images.iter_images(inputs, twin=twin, limits=limits))
    yield from images.prefetch(frames, depth=prefetch)


_FrameHook = Callable[[int, FrameInput, FrameResult, _Pose | None], None]


def _pose_of(poses: Poses | None, index: int) -> _Pose | None:
    if poses is None:
        return (0.0, 0.0, 0.0)
    try:
        return poses.at(index)
    except KeyError:
        return None


def reconstruct(frames: Iterable[FrameInput], rig: Rig, *, poses: Poses | None = None,
                config: ReconstructConfig | None = None,
                out_dir: str | os.PathLike[str] | None = None,
                on_frame: _FrameHook | None = None) -> Reconstruction:
    """Reconstruct every frame, fuse the map and build the occupancy grid.

    Parameters
    ----------
    frames : iterable of FrameInput
        In order; the enumeration index is the frame index (matched to ``poses.frame``).
        :func:`iter_frames` decodes files and videos ahead on a thread.
    rig : Rig
        With a laser plane.
    poses : Poses, optional
        Robot pose per frame (world frame). None: identity poses (a static sensor). A frame
        without a pose is reconstructed but left out of the fused map and the grid (a warning
        gives the count).
    config : ReconstructConfig, optional
    out_dir : path-like, optional
        Stream ``points.ply`` and ``frames.jsonl`` into this folder as frames finish
        (:class:`ReconstructionWriter`): memory stays independent of the number of frames, and
        the result holds no points or records. None: keep them in memory.
    on_frame : callable, optional
        ``on_frame(index, item, result, pose)``, called once per frame that was read, after its
        points and record are out: ``index`` the frame index, ``item`` its
        :class:`FrameInput`, ``result`` the :class:`lasercal.sensing.pipeline.FrameResult`
        (stripe, points in frame C, local map in the robot frame), ``pose`` the robot pose
        ``(x, y, theta)`` used for fusion (world frame; ``(0, 0, 0)`` without poses, None when
        the pose file lacks the frame). An exception it raises ends the run (the streamed files
        are removed).

    Returns
    -------
    Reconstruction

    Raises
    ------
    LasercalError
        If the rig has no laser plane, or ``out_dir`` cannot be written.
    InputImageError
        If a frame's size differs from the rig's camera.
    ConfigError
        If the poses put the grid beyond ``config.occupancy.max_cells`` or a map point beyond
        the voxel map's reach (check the poses' units).
    """
    cfg = ReconstructConfig() if config is None else config
    pipe = FramePipeline(rig, preset=cfg.preset, orientation=cfg.orientation, color=cfg.color,
                         localmap=cfg.localmap, crop_to_plane=cfg.crop_to_plane)
    run = _Run(rig, cfg)
    sink: ReconstructionWriter | _MemorySink = (_MemorySink() if out_dir is None
                                                else ReconstructionWriter(out_dir))
    with sink:
        for i, item in enumerate(frames):
            if item.image is None:
                sink.add_frame(run.skip(i, item), None)
                continue
            t0 = time.perf_counter()
            result = pipe(item.image, off=item.off, frame=i, name=item.name)
            pose = _pose_of(poses, i)
            sink.add_frame(run.add(i, item.name, result, pose, time.perf_counter() - t0),
                           result.tri)
            if on_frame is not None:
                on_frame(i, item, result, pose)
    pipe.finish()
    if run.n_missing:
        warnings.warn(f"poses: {run.n_missing} frame(s) have no pose in the pose file; they are "
                      "left out of the fused map and the occupancy grid", LasercalWarning,
                      stacklevel=2)
    kept = sink.kept() if isinstance(sink, _MemorySink) else None
    return run.result(poses_used=poses is not None, laser_color=pipe.color,
                      out_dir=None if out_dir is None else Path(out_dir), kept=kept)


class _Run:
    """The run's bounded state: counts, voxel map, occupancy counts, path, best local map."""

    def __init__(self, rig: Rig, cfg: ReconstructConfig) -> None:
        self.mount_xy = np.array([rig.mount.x_m, rig.mount.y_m])
        self.fusion = FusionConfig(voxel_m=cfg.voxel_m, nb_neighbors=cfg.nb_neighbors,
                                   std_ratio=cfg.std_ratio)
        self.voxels = VoxelMap(cfg.voxel_m)
        self.grid = OccupancyAccumulator(cfg.occupancy)
        self.trail = PoseTrail()
        self.best: FrameMap | None = None
        self.n_frames = self.n_skipped = self.n_points = self.n_obstacles = self.n_missing = 0
        self.time_s = 0.0
        self.first_error: str | None = None

    def skip(self, i: int, item: FrameInput) -> FrameRecord:
        self.n_frames += 1
        self.n_skipped += 1
        record = FrameRecord(index=i, file=item.name, error=item.error or "unreadable")
        self.first_error = self.first_error or record.error
        return record

    def add(self, i: int, name: str, result: FrameResult, pose: _Pose | None,
            dt: float) -> FrameRecord:
        fm = result.frame_map
        record = FrameRecord(index=i, file=name, n_points=int(result.tri.valid.sum()),
                             obstacles=fm.obstacles, free_range_m=fm.free_range_m,
                             n_no_return=int((~fm.scan_hit).sum()), time_s=dt, pose=pose)
        self.n_frames += 1
        self.n_points += record.n_points
        self.n_obstacles += len(fm.obstacles)
        self.time_s += dt
        if self.best is None or len(fm.obstacles) >= len(self.best.obstacles):
            self.best = fm
        if pose is None:
            self.n_missing += 1
        else:
            self._fuse(fm, pose)
        return record

    def _fuse(self, fm: FrameMap, pose: _Pose) -> None:
        """The frame's points into the voxel map and its scan's rays into the grid (world)."""
        T = T_world_robot(*pose)
        self.voxels.add(fm.points_robot @ T[:3, :3].T + T[:3, 3])
        hit = fm.scan_hit
        r, b = fm.scan_range_m[hit], fm.scan_bearing_rad[hit]
        ends = np.column_stack([r * np.cos(b), r * np.sin(b)]) @ T[:2, :2].T + T[:2, 3]
        origin = T[:2, :2] @ self.mount_xy + T[:2, 3]
        self.grid.add(np.broadcast_to(origin, ends.shape), ends, ~fm.scan_floor[hit])
        self.trail.add(pose)

    def result(self, *, poses_used: bool, laser_color: ColorChoice | None,
               out_dir: Path | None, kept: _Kept | None) -> Reconstruction:
        return Reconstruction(
            n_frames=self.n_frames, n_skipped=self.n_skipped, n_points=self.n_points,
            n_obstacles=self.n_obstacles, time_s=self.time_s, first_error=self.first_error,
            occupancy=self.grid.grid(), best_map=self.best, path=self.trail.poses(),
            poses_used=poses_used, laser_color=laser_color, map_voxels=self.voxels.centroids(),
            fusion=self.fusion, out_dir=out_dir, _kept=kept)


def write_reconstruction(out_dir: str | os.PathLike[str], rec: Reconstruction, *,
                         birdseye: bool = True) -> list[Path]:
    """Write the reconstruct files into a folder.

    Writes ``points.ply`` (frame C; x, y, z, u, v, frame, sigma_z) and ``frames.jsonl`` (unless
    :func:`reconstruct` streamed them into this folder already), ``map.ply`` and ``map.pcd``
    (fused, world frame), ``occupancy.png`` + ``occupancy.yaml`` (ROS ``map_server``) and
    ``birdseye.png``. Each file is written atomically, in place: for a folder that is replaced as
    a whole or not at all (what ``lasercal reconstruct`` does), pass the folder
    :func:`lasercal.io.outdir.output_folder` yields (and stream into it).

    Parameters
    ----------
    out_dir : path-like
        Created if missing.
    rec : Reconstruction
    birdseye : bool
        Also render ``birdseye.png`` (matplotlib).

    Returns
    -------
    list of Path
        The files written, the streamed ones included.

    Raises
    ------
    LasercalError
        If the folder cannot be created or written.
    ConfigError
        If ``rec`` was streamed into another folder.
    """
    from lasercal.io.pointcloud import write_point_cloud, write_points_ply
    from lasercal.sensing.occupancy import save_occupancy

    out = _make_folder(out_dir)
    if rec.out_dir is not None and rec.out_dir.resolve() != out.resolve():
        raise ConfigError(f"write_reconstruction: the points and frame records were streamed "
                          f"to {rec.out_dir}; write the rest there, not to {out}")
    files = [out / n for n in ("points.ply", "frames.jsonl", "map.ply", "map.pcd",
                               "occupancy.png", "occupancy.yaml")]
    if rec.out_dir is None:
        write_points_ply(files[0], rec.p_cam, rec.uv, rec.frame, rec.sigma_z)
        files[1].write_text("".join(json.dumps(f.to_json()) + "\n" for f in rec.frames),
                            encoding="utf-8")
    write_point_cloud(files[2], rec.map_points)
    write_point_cloud(files[3], rec.map_points)
    save_occupancy(files[4], rec.occupancy)
    if birdseye:
        files.append(_write_birdseye(out / "birdseye.png", rec))
    return files


def _write_birdseye(path: Path, rec: Reconstruction) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from lasercal.plots.localmap import plot_birdseye, plot_world_map

    fig = Figure(figsize=(11, 5), dpi=100)
    ax1, ax2 = fig.subplots(1, 2)
    plot_birdseye(ax1, rec.best_map)
    plot_world_map(ax2, rec)
    fig.tight_layout()
    fig.savefig(path)
    return path
