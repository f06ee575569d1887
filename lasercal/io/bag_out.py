"""Write lasercal's results as a ROS 2 MCAP bag, for RViz, Foxglove and ``ros2 bag play``.

:class:`BagWriter` writes one ``.mcap`` file (ROS 2 Humble message definitions, CDR) with
``rosbags``: per frame the stripe's points as ``sensor_msgs/PointCloud2`` in the camera's
optical frame, the local map's scan as ``sensor_msgs/LaserScan`` in the robot frame
(:func:`scan_from_frame_map`), the robot pose on ``/tf``, the fused ``nav_msgs/OccupancyGrid``,
the rig's mount as a static transform on ``/tf_static``, and for ``navigate`` the commands
(``geometry_msgs/Twist``) and decisions (JSON in ``std_msgs/String``). Topic names and frame ids
are a :class:`BagLayout`; ``docs/ros.md`` lists them with the conventions (REP-103, REP-105).

The bag is written in a hidden folder beside the target and renamed onto it when the ``with``
block ends without an exception; an exception or Ctrl-C removes it, leaving no half bag and
the target as it was.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.stores import ros2_humble as ros
from scipy.spatial.transform import Rotation

from lasercal.errors import ConfigError
from lasercal.frames import Mount, T_world_robot
from lasercal.nav.kinematics import DriveSpec, body_velocity
from lasercal.sensing.localmap import FrameMap, LocalMapConfig
from lasercal.sensing.occupancy import OccupancyAccumulator, OccupancyConfig, OccupancyGrid

if TYPE_CHECKING:
    from lasercal.nav.control import WheelCommand
    from lasercal.nav.table1 import NavDecision
    from lasercal.sensing.pipeline import FrameResult

__all__ = ["BagLayout", "BagWriter", "FrameRecorder", "LaserScanData", "NavRecorder",
           "scan_from_frame_map"]

_POINT_FIELDS = ("x", "y", "z", "sigma_z", "u", "v")
_FLOAT32 = 7  # sensor_msgs/PointField.FLOAT32
_NO_RETURN = 1e300  # sorts between an obstacle's range and a floor return's inf
# /tf_static is latched in ROS 2 (transient local): a late subscriber still gets the mount
_LATCHED = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
               QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)


@dataclass(frozen=True)
class BagLayout:
    """Topic names and frame ids of a bag :class:`BagWriter` writes.

    Attributes
    ----------
    points_topic, scan_topic, grid_topic : str
        PointCloud2, LaserScan and OccupancyGrid.
    tf_topic, tf_static_topic : str
        Robot poses and the camera mount (``tf2_msgs/TFMessage``).
    cmd_vel_topic, decisions_topic : str
        Twist commands and the policy's decisions (``std_msgs/String``, JSON).
    camera_frame : str
        Frame C (REP-103 optical frame: x right, y down, z forward).
    robot_frame : str
        Frame R (REP-103 body frame: x forward, y left, z up; lasercal's origin is on the
        floor, which REP-120 would call ``base_footprint``).
    world_frame : str
        Frame W of the poses and the grid (``map``, or ``odom`` for poses from odometry).
    """

    points_topic: str = "/lasercal/points"
    scan_topic: str = "/lasercal/scan"
    grid_topic: str = "/lasercal/map"
    tf_topic: str = "/tf"
    tf_static_topic: str = "/tf_static"
    cmd_vel_topic: str = "/cmd_vel"
    decisions_topic: str = "/lasercal/decisions"
    camera_frame: str = "camera_optical"
    robot_frame: str = "base_link"
    world_frame: str = "map"

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            topic = f.name.endswith("_topic")
            if not value or value.startswith("/") != topic or " " in value:
                want = "a topic name starting with '/'" if topic else "a frame id without '/'"
                raise ConfigError(f"BagLayout.{f.name}: expected {want}, got {value!r}")


@dataclass(frozen=True, eq=False)
class LaserScanData:
    """The fields of a ``sensor_msgs/LaserScan``, robot frame.

    Attributes
    ----------
    angle_min : float
        Bearing of the first beam, radians (counter-clockwise from robot x: beams run right
        to left).
    angle_increment : float
        Between beams, radians (0 with one beam).
    ranges : (B,) float32 array
        Metres: an obstacle's range; ``inf`` where the laser meets the floor (nothing in the
        way); ``nan`` where the stripe has no return (REP-117 "invalid": lasercal reads a
        missing stripe as danger, not free space).
    range_min, range_max : float
        Metres.
    """

    angle_min: float
    angle_increment: float
    ranges: NDArray[np.float32]
    range_min: float
    range_max: float

    @property
    def angle_max(self) -> float:
        """Bearing of the last beam, radians."""
        return self.angle_min + self.angle_increment * max(self.ranges.size - 1, 0)

    @property
    def angles(self) -> NDArray[np.float64]:
        """Bearing of every beam, radians."""
        return np.asarray(self.angle_min + self.angle_increment * np.arange(self.ranges.size),
                          dtype=np.float64)


def scan_from_frame_map(fmap: FrameMap, *, config: LocalMapConfig | None = None) -> LaserScanData:
    """A frame's per-column scan as evenly spaced LaserScan beams.

    A scan column's bearing depends on its pixel and on whether it hit something, so columns
    are not evenly spaced; LaserScan beams are. As many beams as columns span the columns'
    bearings; each beam takes the most cautious of the columns whose bearing rounds to it
    (the nearest obstacle, else a missing return, else floor), and a beam that no column
    rounds to (a pinhole's columns are sparsest at the image centre) the nearest column's.

    Parameters
    ----------
    fmap : FrameMap
        From the frame pipeline (:mod:`lasercal.sensing.localmap`).
    config : LocalMapConfig, optional
        The local map's configuration: ``max_range_m`` becomes ``range_max``.

    Returns
    -------
    LaserScanData
        Values as documented there.
    """
    cfg = LocalMapConfig() if config is None else config
    bearing = np.asarray(fmap.scan_bearing_rad, dtype=np.float64)
    n = bearing.size
    if n == 0:
        return LaserScanData(0.0, 0.0, np.zeros(0, np.float32), 0.0, cfg.max_range_m)
    obstacle = fmap.scan_hit & ~fmap.scan_floor
    key = np.where(obstacle, fmap.scan_range_m, np.where(fmap.scan_hit, np.inf, _NO_RETURN))
    lo = float(bearing.min())
    inc = (float(bearing.max()) - lo) / (n - 1) if n > 1 else 0.0
    beam = np.zeros(n, np.intp) if inc == 0 else np.rint((bearing - lo) / inc).astype(np.intp)
    per_beam = np.full(n, np.nan)
    np.fmin.at(per_beam, beam, key)  # fmin: the NaN start gives way to the first column
    empty = np.flatnonzero(np.isnan(per_beam))
    if empty.size:
        order = np.argsort(bearing)
        b_sorted = bearing[order]
        j = np.clip(np.searchsorted(b_sorted, lo + inc * empty), 1, n - 1)
        left_nearer = (lo + inc * empty) - b_sorted[j - 1] <= b_sorted[j] - (lo + inc * empty)
        per_beam[empty] = key[order[np.where(left_nearer, j - 1, j)]]
    ranges = np.where(per_beam == _NO_RETURN, np.nan, per_beam).astype(np.float32)
    return LaserScanData(lo, inc, ranges, 0.0, cfg.max_range_m)


def _time(stamp_s: float) -> tuple[int, ros.builtin_interfaces__msg__Time]:
    """Nanoseconds and the ROS time of ``stamp_s`` seconds (refused if negative or not finite)."""
    if not (np.isfinite(stamp_s) and stamp_s >= 0):
        raise ConfigError(f"stamp: expected a finite time >= 0 s, got {stamp_s}")
    ns = int(round(float(stamp_s) * 1e9))
    return ns, ros.builtin_interfaces__msg__Time(sec=ns // 10**9, nanosec=ns % 10**9)


def _transform(stamp: ros.builtin_interfaces__msg__Time, parent: str, child: str,
               T: NDArray[np.float64]) -> ros.geometry_msgs__msg__TransformStamped:
    qx, qy, qz, qw = (float(c) for c in Rotation.from_matrix(T[:3, :3]).as_quat())
    return ros.geometry_msgs__msg__TransformStamped(
        header=ros.std_msgs__msg__Header(stamp=stamp, frame_id=parent), child_frame_id=child,
        transform=ros.geometry_msgs__msg__Transform(
            translation=ros.geometry_msgs__msg__Vector3(x=float(T[0, 3]), y=float(T[1, 3]),
                                                        z=float(T[2, 3])),
            rotation=ros.geometry_msgs__msg__Quaternion(x=qx, y=qy, z=qz, w=qw)))


class BagWriter:
    """Write a ROS 2 MCAP bag of lasercal's results; use it as a context manager.

    Each ``write_*`` call adds one message stamped ``stamp_s`` (seconds, the frame's time;
    header stamp and log time alike). Topics appear when first written. With a ``mount``, the
    static transform robot frame -> camera frame is written on ``/tf_static`` at the first
    message's time.

    Parameters
    ----------
    path : path-like
        The ``.mcap`` file to write; its folder must exist. An existing file is replaced when
        the bag is complete.
    mount : Mount, optional
        The rig's mount (``T_robot_cam``); None: no static transform.
    layout : BagLayout, optional
        Topic names and frame ids.

    Raises
    ------
    ConfigError
        When ``path`` does not end in ``.mcap``, is a folder, or its folder does not exist.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as d:
    ...     with BagWriter(Path(d) / "out.mcap", mount=Mount()) as bag:
    ...         bag.write_twist(1.5, 0.2, 0.0)
    ...     bag.counts
    {'/tf_static': 1, '/cmd_vel': 1}
    """

    def __init__(self, path: str | os.PathLike[str], *, mount: Mount | None = None,
                 layout: BagLayout | None = None) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".mcap":
            raise ConfigError(f"{self.path}: lasercal writes a ROS 2 bag as one MCAP file; "
                              "name it FILE.mcap")
        if self.path.is_dir():
            raise ConfigError(f"{self.path}: is a folder; give a FILE.mcap to write")
        if not self.path.parent.is_dir():
            raise ConfigError(f"{self.path}: the folder {self.path.parent} does not exist")
        self.layout = BagLayout() if layout is None else layout
        self._mount = mount
        self._typestore = get_typestore(Stores.ROS2_HUMBLE)
        self._tmp: Path | None = None
        self._writer: Writer | None = None
        self._connections: dict[str, Connection] = {}
        self._counts: dict[str, int] = {}
        self._static_pending = mount is not None

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic, in the order the topics first appeared."""
        return dict(self._counts)

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> Literal[False]:
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False

    def open(self) -> None:
        """Start the bag in a hidden folder beside ``path``."""
        if self._writer is not None:
            raise ConfigError(f"{self.path}: the bag is open already")
        self._tmp = self.path.with_name(f".{self.path.stem}.{uuid.uuid4().hex[:12]}.tmp")
        writer = Writer(self._tmp, version=Writer.VERSION_LATEST,
                        storage_plugin=StoragePlugin.MCAP)
        writer.open()
        self._writer = writer

    def close(self) -> None:
        """Finish the bag and rename it onto ``path``."""
        writer, tmp = self._require_open(), self._tmp
        assert tmp is not None
        self._writer = self._tmp = None
        try:
            writer.close()
            os.replace(tmp / f"{tmp.name}.mcap", self.path)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    def abort(self) -> None:
        """Drop the bag: nothing is left at ``path`` or beside it."""
        writer, tmp = self._writer, self._tmp
        self._writer = self._tmp = None
        if writer is not None:
            writer.abort()
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)

    def _require_open(self) -> Writer:
        if self._writer is None:
            raise ConfigError(f"{self.path}: the bag is not open; write inside 'with BagWriter'")
        return self._writer

    def _write(self, topic: str, msg: Any, ns: int, qos: tuple[Qos, ...] = ()) -> None:
        writer = self._require_open()
        if self._static_pending:
            self._static_pending = False
            self._write_static(ns)
        msgtype = msg.__msgtype__
        conn = self._connections.get(topic)
        if conn is None:
            conn = writer.add_connection(topic, msgtype, typestore=self._typestore,
                                         offered_qos_profiles=qos)
            self._connections[topic] = conn
            self._counts[topic] = 0
        writer.write(conn, ns, self._typestore.serialize_cdr(msg, msgtype))
        self._counts[topic] += 1

    def _write_static(self, ns: int) -> None:
        assert self._mount is not None
        stamp = ros.builtin_interfaces__msg__Time(sec=ns // 10**9, nanosec=ns % 10**9)
        tf = _transform(stamp, self.layout.robot_frame, self.layout.camera_frame,
                        self._mount.T_robot_cam)
        self._write(self.layout.tf_static_topic, ros.tf2_msgs__msg__TFMessage(transforms=[tf]),
                    ns, (_LATCHED,))

    def _header(self, stamp: ros.builtin_interfaces__msg__Time,
                frame_id: str) -> ros.std_msgs__msg__Header:
        return ros.std_msgs__msg__Header(stamp=stamp, frame_id=frame_id)

    def write_points(self, stamp_s: float, p_cam: ArrayLike, sigma_z: ArrayLike,
                     uv: ArrayLike) -> None:
        """One frame's points as a PointCloud2 in the camera frame.

        Fields ``x, y, z, sigma_z, u, v``, float32 little-endian, 24 bytes a point, one row.

        Parameters
        ----------
        stamp_s : float
            Frame time, seconds.
        p_cam : (N, 3) float array, metres, frame C
        sigma_z : (N,) float array, metres
            Depth standard deviation of each point.
        uv : (N, 2) float array, pixels
            Where each point was seen.

        Raises
        ------
        ConfigError
            On mismatched shapes, a bad stamp, or a closed bag.
        """
        p = np.asarray(p_cam, dtype=np.float64)
        s = np.asarray(sigma_z, dtype=np.float64)
        q = np.asarray(uv, dtype=np.float64)
        if p.ndim != 2 or p.shape[1] != 3 or s.shape != (len(p),) or q.shape != (len(p), 2):
            raise ConfigError(f"p_cam, sigma_z, uv: expected (N, 3), (N,), (N, 2), got "
                              f"{p.shape}, {s.shape}, {q.shape}")
        ns, stamp = _time(stamp_s)
        table = np.empty((len(p), len(_POINT_FIELDS)), dtype="<f4")
        table[:, :3], table[:, 3], table[:, 4:] = p, s, q
        step = 4 * len(_POINT_FIELDS)
        msg = ros.sensor_msgs__msg__PointCloud2(
            header=self._header(stamp, self.layout.camera_frame), height=1, width=len(p),
            fields=[ros.sensor_msgs__msg__PointField(name=name, offset=4 * i, datatype=_FLOAT32,
                                                     count=1)
                    for i, name in enumerate(_POINT_FIELDS)],
            is_bigendian=False, point_step=step, row_step=step * len(p),
            data=table.view(np.uint8).ravel(), is_dense=bool(np.isfinite(table).all()))
        self._write(self.layout.points_topic, msg, ns)

    def write_scan(self, stamp_s: float, scan: LaserScanData) -> None:
        """One frame's scan as a LaserScan in the robot frame (:func:`scan_from_frame_map`).

        Parameters
        ----------
        stamp_s : float
            Frame time, seconds.
        scan : LaserScanData
        """
        ns, stamp = _time(stamp_s)
        msg = ros.sensor_msgs__msg__LaserScan(
            header=self._header(stamp, self.layout.robot_frame), angle_min=scan.angle_min,
            angle_max=scan.angle_max, angle_increment=scan.angle_increment, time_increment=0.0,
            scan_time=0.0, range_min=scan.range_min, range_max=scan.range_max,
            ranges=np.asarray(scan.ranges, dtype=np.float32),
            intensities=np.zeros(0, dtype=np.float32))
        self._write(self.layout.scan_topic, msg, ns)

    def write_grid(self, stamp_s: float, grid: OccupancyGrid) -> None:
        """The occupancy grid as a ``nav_msgs/OccupancyGrid`` in the world frame.

        ``cells[iy, ix]`` with row 0 at the smallest y is ROS's row-major order from cell
        (0, 0), and ``origin_xy`` its lower-left corner: the values (-1 unknown, 0 free,
        100 occupied) are written as they are.

        Parameters
        ----------
        stamp_s : float
            Seconds (the last frame's time).
        grid : OccupancyGrid
        """
        ns, stamp = _time(stamp_s)
        height, width = grid.cells.shape
        origin = ros.geometry_msgs__msg__Pose(
            position=ros.geometry_msgs__msg__Point(x=float(grid.origin_xy[0]),
                                                   y=float(grid.origin_xy[1]), z=0.0),
            orientation=ros.geometry_msgs__msg__Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
        msg = ros.nav_msgs__msg__OccupancyGrid(
            header=self._header(stamp, self.layout.world_frame),
            info=ros.nav_msgs__msg__MapMetaData(map_load_time=stamp,
                                                resolution=float(grid.resolution_m),
                                                width=width, height=height, origin=origin),
            data=np.ascontiguousarray(grid.cells, dtype=np.int8).ravel())
        self._write(self.layout.grid_topic, msg, ns)

    def write_pose(self, stamp_s: float, x: float, y: float, theta: float) -> None:
        """The robot pose as the transform world frame -> robot frame on ``/tf``.

        Parameters
        ----------
        stamp_s : float
            Seconds.
        x, y : float
            Metres, frame W.
        theta : float
            Heading, radians, counter-clockwise from W's x axis.
        """
        ns, stamp = _time(stamp_s)
        T = np.eye(4)
        c, s = np.cos(theta), np.sin(theta)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:2, 3] = x, y
        tf = _transform(stamp, self.layout.world_frame, self.layout.robot_frame, T)
        self._write(self.layout.tf_topic, ros.tf2_msgs__msg__TFMessage(transforms=[tf]), ns)

    def write_twist(self, stamp_s: float, v: float, omega: float) -> None:
        """A velocity command as ``geometry_msgs/Twist`` (robot frame; no header).

        Parameters
        ----------
        stamp_s : float
            Seconds (the log time: Twist has no stamp).
        v : float
            Forward speed, m/s (``linear.x``).
        omega : float
            Turn rate, rad/s, counter-clockwise positive (``angular.z``).
        """
        ns, _ = _time(stamp_s)
        vec = ros.geometry_msgs__msg__Vector3
        msg = ros.geometry_msgs__msg__Twist(linear=vec(x=float(v), y=0.0, z=0.0),
                                            angular=vec(x=0.0, y=0.0, z=float(omega)))
        self._write(self.layout.cmd_vel_topic, msg, ns)

    def write_decision(self, stamp_s: float, decision: Mapping[str, Any]) -> None:
        """A policy decision as JSON in ``std_msgs/String`` (a ``decisions.jsonl`` line).

        Parameters
        ----------
        stamp_s : float
            Seconds.
        decision : mapping
            JSON-able.
        """
        ns, _ = _time(stamp_s)
        self._write(self.layout.decisions_topic,
                    ros.std_msgs__msg__String(data=json.dumps(dict(decision))), ns)


class FrameRecorder:
    """``on_frame`` for :func:`lasercal.sensing.reconstruct.reconstruct`: each frame into a bag.

    Per frame: the valid points (PointCloud2), the local map's scan (LaserScan) and, with a pose,
    the robot's transform (``/tf``), stamped with the frame's time.

    Parameters
    ----------
    writer : BagWriter
        Open.
    stamps : sequence of float, optional
        Each frame's time, seconds (a bag's header stamps, a pose file's ``t``); frames beyond
        it, or all without it, are stamped ``index / rate_hz``.
    rate_hz : float
        The frame rate assumed where no stamp is known.
    clock : callable, optional
        ``clock(index)``: the frame's time as its source recorded it (a bag's stamp, a
        camera's arrival time), or None when it has none; asked first.
    """

    def __init__(self, writer: BagWriter, *, stamps: Sequence[float] | None = None,
                 rate_hz: float = 30.0,
                 clock: Callable[[int], float | None] | None = None) -> None:
        self.writer, self.rate_hz, self._clock = writer, rate_hz, clock
        self.stamps = [] if stamps is None else [float(t) for t in stamps]
        self.last_stamp = 0.0

    def stamp(self, index: int) -> float:
        """The time of frame ``index``, seconds."""
        t = None if self._clock is None else self._clock(index)
        if t is not None:
            return t
        return self.stamps[index] if index < len(self.stamps) else index / self.rate_hz

    def __call__(self, index: int, item: object, result: FrameResult,
                 pose: tuple[float, float, float] | None) -> None:
        """Write one frame (the ``on_frame`` signature of ``reconstruct``)."""
        t = self.last_stamp = self.stamp(index)
        tri = result.tri
        self.writer.write_points(t, tri.p_cam[tri.valid], tri.sigma_z[tri.valid],
                                 tri.uv[tri.valid])
        self.writer.write_scan(t, scan_from_frame_map(result.frame_map))
        if pose is not None:
            self.writer.write_pose(t, *pose)


class NavRecorder:
    """``on_frame`` for :func:`lasercal.nav.replay.replay_sequence`: each frame into a bag.

    Per frame, stamped with its time: what :class:`FrameRecorder` writes (points, scan, the
    robot's pose on ``/tf``), the policy's command as a ``geometry_msgs/Twist`` and its decision
    as JSON in a ``std_msgs/String``; the frames' scans are fused into an occupancy grid, which
    :meth:`finish` writes at the last frame's time.

    Parameters
    ----------
    writer : BagWriter
        Open.
    clock : callable
        ``clock(index)``: the time of replayed frame ``index``, seconds.
    drive : DriveSpec, optional
        The kinematics that turn wheel speeds into the Twist's ``v`` and ``omega``.
    mount : Mount, optional
        The rig's mount: the scan rays start at the camera's floor position.
    occupancy : OccupancyConfig, optional
        The grid's resolution and margins.
    """

    def __init__(self, writer: BagWriter, *, clock: Callable[[int], float],
                 drive: DriveSpec | None = None, mount: Mount | None = None,
                 occupancy: OccupancyConfig | None = None) -> None:
        self.writer, self._clock = writer, clock
        self.drive = DriveSpec() if drive is None else drive
        m = Mount() if mount is None else mount
        self._mount_xy = np.array([m.x_m, m.y_m])
        self._grid = OccupancyAccumulator(occupancy)
        self.last_stamp = 0.0

    def __call__(self, index: int, item: Any, result: FrameResult, command: WheelCommand,
                 decision: NavDecision, pose: tuple[float, float, float]) -> None:
        """Write one frame (the ``on_frame`` signature of ``replay_sequence``)."""
        t = self.last_stamp = self._clock(index)
        tri, fm = result.tri, result.frame_map
        self.writer.write_points(t, tri.p_cam[tri.valid], tri.sigma_z[tri.valid],
                                 tri.uv[tri.valid])
        self.writer.write_scan(t, scan_from_frame_map(fm))
        self.writer.write_pose(t, *pose)
        v, omega = body_velocity(command.omega_l, command.omega_r, drive=self.drive)
        self.writer.write_twist(t, float(v), float(omega))
        self.writer.write_decision(t, {"frame": index, "name": str(getattr(item, "name", "")),
                                       **decision.as_dict(), "omega_l": command.omega_l,
                                       "omega_r": command.omega_r})
        self._add_scan(fm, pose)

    def _add_scan(self, fm: FrameMap, pose: tuple[float, float, float]) -> None:
        """The scan's rays into the grid, world frame (as ``reconstruct`` fuses them)."""
        T = T_world_robot(*pose)
        hit = fm.scan_hit
        r, b = fm.scan_range_m[hit], fm.scan_bearing_rad[hit]
        ends = np.column_stack([r * np.cos(b), r * np.sin(b)]) @ T[:2, :2].T + T[:2, 3]
        origin = T[:2, :2] @ self._mount_xy + T[:2, 3]
        self._grid.add(np.broadcast_to(origin, ends.shape), ends, ~fm.scan_floor[hit])

    def finish(self) -> OccupancyGrid:
        """Write the fused grid at the last frame's time; return it."""
        grid = self._grid.grid()
        self.writer.write_grid(self.last_stamp, grid)
        return grid
