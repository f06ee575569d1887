"""Read ROS bags: image frames with their time stamps, odometry as poses, camera_info as a camera.

ROS 1 bags (``.bag``), ROS 2 bag folders (``metadata.yaml`` with sqlite3 or MCAP storage) and
bare ``.mcap`` or ``.db3`` files are read with ``rosbags`` (pure Python, no ROS install):
:func:`bag_topics` lists what a bag holds, :func:`choose_image_topic` picks the camera,
:func:`iter_bag_frames` decodes its ``sensor_msgs/Image`` (rgb8, bgr8, mono8) or
``sensor_msgs/CompressedImage`` (JPEG, PNG) messages one at a time as RGB frames,
:func:`read_odometry` turns ``nav_msgs/Odometry`` into :class:`lasercal.io.poses.Poses`, and
:func:`poses_at` interpolates them at the frame times. :func:`read_camera_info` and
:func:`check_camera_info` compare a recorded ``sensor_msgs/CameraInfo`` with the rig's camera.
:func:`pair_alternate` pairs frames of a laser switched on and off frame by frame.

A frame's time is its header stamp, or the time it was logged when the stamp is zero. Frames are
numbered by their position among the image topic's messages (0-based), and ``start``, ``stop``
and ``every`` select them as a Python slice does. A frame that cannot be decoded (an encoding
lasercal does not read, truncated data, a size above the :class:`ImageLimits`) carries its
error; a file that is not a readable bag, or a topic it does not have, is an
:class:`InputImageError` naming the bag and the problem. ``docs/ros.md`` lists the message types,
frames and conventions.
"""

from __future__ import annotations

import os
import warnings
from collections import deque
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag1 import ReaderError as Ros1ReaderError
from rosbags.rosbag2 import ReaderError as Ros2ReaderError
from rosbags.typesys import Stores, get_typestore

from lasercal.camera import Camera
from lasercal.errors import (
    ConfigError,
    InputImageError,
    LasercalWarning,
    PoseFileError,
    RigFileError,
)
from lasercal.frames import wrap_angle
from lasercal.io.poses import Poses
from lasercal.sensing.image_header import ImageLimits, image_header_size

if TYPE_CHECKING:
    from lasercal.sensing.reconstruct import FrameInput

__all__ = [
    "BAG_SUFFIXES",
    "IMAGE_MSGTYPES",
    "TWIST_MSGTYPES",
    "BagFrame",
    "TopicInfo",
    "Twists",
    "bag_topics",
    "check_camera_info",
    "choose_camera_info_topic",
    "choose_image_topic",
    "choose_twist_topic",
    "frame_period",
    "frame_stamps",
    "is_bag",
    "iter_bag_frames",
    "pair_alternate",
    "pair_by_stamp",
    "poses_at",
    "read_camera_info",
    "read_odometry",
    "read_twists",
    "twist_at",
]

#: File name endings read as bags (lower case); a folder with ``metadata.yaml`` is a ROS 2 bag.
BAG_SUFFIXES = (".bag", ".mcap", ".db3")
#: Message types read as camera frames.
IMAGE_MSGTYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
#: Message types read as velocity commands (``cmd_vel``).
TWIST_MSGTYPES = ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped")
_ODOMETRY = "nav_msgs/msg/Odometry"
_CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
_RAW_CHANNELS = {"rgb8": 3, "bgr8": 3, "mono8": 1}
_READ_ERRORS = (AnyReaderError, Ros1ReaderError, Ros2ReaderError)
# ROS names of the distortion models lasercal's Camera holds, with their coefficient counts
_DISTORTION = {"plumb_bob": ("pinhole", 5), "rational_polynomial": ("pinhole", 8),
               "equidistant": ("fisheye", 4)}


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag.

    Attributes
    ----------
    name : str
        Topic name, e.g. ``/camera/image_raw``.
    msgtype : str
        ROS 2 style type name (``sensor_msgs/msg/Image``; ROS 1 names are converted), or the
        types joined by ``|`` when connections of one topic disagree.
    count : int
        Messages on the topic.
    """

    name: str
    msgtype: str
    count: int


@dataclass(frozen=True, eq=False)
class BagFrame:
    """One camera frame read from a bag.

    Attributes
    ----------
    name : str
        What to call the frame in messages: ``run.bag#000012``.
    index : int
        Position among the image topic's messages, 0-based (before ``start``/``every``).
    stamp_s : float
        Header stamp, seconds; the log time when the stamp is zero.
    log_time_s : float
        When the message was recorded, seconds.
    image : (H, W, 3) uint8 array or None
        RGB pixels; None when the frame could not be decoded (``error`` says why).
    error : str or None
        Why the frame could not be decoded.
    off : (H, W, 3) uint8 array or None
        The laser-off twin (:func:`pair_alternate`).
    """

    name: str
    index: int
    stamp_s: float
    log_time_s: float
    image: NDArray[np.uint8] | None
    error: str | None = None
    off: NDArray[np.uint8] | None = None

    def to_input(self) -> FrameInput:
        """The frame, timed by its stamp, as a :class:`lasercal.sensing.reconstruct.FrameInput`."""
        # imported here: the frame pipeline is heavy and may itself read bags
        from lasercal.sensing.reconstruct import FrameInput

        return FrameInput(self.name, self.image, self.off, self.error, time_s=self.stamp_s)


def is_bag(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names a bag: a :data:`BAG_SUFFIXES` file or a folder with metadata.yaml.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    bool
        Judged from the name (and, for a folder, its ``metadata.yaml``); the file is not opened.
    """
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.suffix.lower() in BAG_SUFFIXES


@contextmanager
def _open_bag(path: Path) -> Iterator[AnyReader]:
    """An open AnyReader on ``path``; any failure to open is an InputImageError naming it."""
    if not path.exists():
        raise InputImageError(f"{path}: no such file or folder")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except (*_READ_ERRORS, OSError) as err:  # OSError: a folder without metadata.yaml
        raise InputImageError(f"{path}: not a readable ROS bag ({err})") from None
    try:
        yield reader
    finally:
        reader.close()


def _topic_infos(reader: AnyReader) -> list[TopicInfo]:
    infos = []
    for name, info in reader.topics.items():
        types = info.msgtype or "|".join(sorted({c.msgtype for c in info.connections}))
        infos.append(TopicInfo(name, types, int(info.msgcount)))
    return infos


def bag_topics(path: str | os.PathLike[str]) -> list[TopicInfo]:
    """List the topics of a bag.

    Parameters
    ----------
    path : path-like
        A ROS 1 ``.bag``, a ROS 2 bag folder (sqlite3 or MCAP storage), or a bare ``.mcap`` or
        ``.db3`` file.

    Returns
    -------
    list of TopicInfo
        Sorted by name.

    Raises
    ------
    InputImageError
        When the path is missing or not a readable bag (named, with the reason).
    """
    with _open_bag(Path(path)) as reader:
        return _topic_infos(reader)


def _listing(topics: Iterable[TopicInfo], types: Sequence[str] | None = None) -> str:
    names = [t.name for t in topics if types is None or t.msgtype in types]
    return ", ".join(names) if names else "none"


def choose_image_topic(topics: Sequence[TopicInfo], requested: str | None, *,
                       bag: str | os.PathLike[str] = "bag") -> str:
    """Pick the camera topic: the one requested, else the bag's only image topic.

    Parameters
    ----------
    topics : sequence of TopicInfo
        From :func:`bag_topics`.
    requested : str or None
        The topic asked for (``--topic``); None: choose.
    bag : path-like
        The bag, for messages.

    Returns
    -------
    str
        The topic name.

    Raises
    ------
    InputImageError
        When the requested topic is absent or not an image topic, when the bag has no image
        topic, or has several and none was requested; the message lists the image topics.

    Examples
    --------
    >>> choose_image_topic([TopicInfo("/cam", "sensor_msgs/msg/Image", 3)], None)
    '/cam'
    """
    images = [t for t in topics if t.msgtype in IMAGE_MSGTYPES]
    listing = _listing(images)
    if requested is not None:
        hit = [t for t in topics if t.name == requested]
        if not hit:
            raise InputImageError(f"{bag}: no topic {requested}; its image topics: {listing}")
        if hit[0].msgtype not in IMAGE_MSGTYPES:
            raise InputImageError(f"{bag}: topic {requested} is {hit[0].msgtype}, not an image "
                                  f"topic; its image topics: {listing}")
        return requested
    if not images:
        raise InputImageError(f"{bag}: no sensor_msgs/Image or CompressedImage topic; its "
                              f"topics: {_listing(topics)}")
    if len(images) > 1:
        raise InputImageError(f"{bag}: several image topics ({listing}); use --topic")
    return images[0].name


def _connections(reader: AnyReader, path: Path, topic: str,
                 types: Sequence[str]) -> list[Connection]:
    """The reader's connections of ``topic``, refused unless it has them and of ``types``."""
    infos = _topic_infos(reader)
    hit = [t for t in infos if t.name == topic]
    if not hit:
        raise InputImageError(f"{path}: no topic {topic}; its topics: {_listing(infos)}")
    if hit[0].msgtype not in types:
        raise InputImageError(f"{path}: topic {topic} is {hit[0].msgtype}, expected "
                              f"{' or '.join(types)}")
    return [c for c in reader.connections if c.topic == topic]


def _raw_messages(reader: AnyReader, path: Path,
                  connections: list[Connection]) -> Iterator[tuple[Connection, int, bytes]]:
    """``(connection, log time ns, raw bytes)`` in log-time order; a damaged bag is refused."""
    try:
        yield from reader.messages(connections=connections)
    except _READ_ERRORS as err:
        raise InputImageError(f"{path}: the bag is damaged ({err})") from None


def _deserialize(reader: AnyReader, raw: bytes, msgtype: str, name: str) -> Any:
    try:
        return reader.deserialize(raw, msgtype)
    except AnyReaderError as err:
        raise InputImageError(f"{name}: cannot read the {msgtype} message ({err})") from None


def _messages(reader: AnyReader, path: Path, connections: list[Connection],
              topic: str) -> Iterator[tuple[Connection, int, Any]]:
    """``(connection, log time ns, message)``; a message that does not deserialize is refused."""
    for conn, t_ns, raw in _raw_messages(reader, path, connections):
        yield conn, t_ns, _deserialize(reader, raw, conn.msgtype, f"{path} {topic}")


def _stamp_s(header: Any, t_ns: int) -> float:
    """Header stamp in seconds; the log time when the stamp is zero (a driver that sets none)."""
    sec, nsec = int(header.stamp.sec), int(header.stamp.nanosec)
    return sec + nsec * 1e-9 if sec or nsec else t_ns * 1e-9


def _check_selection(start: int, stop: int | None, every: int) -> None:
    if start < 0 or (stop is not None and stop < start) or every < 1:
        raise ConfigError(f"start, stop, every: want 0 <= start <= stop and every >= 1, got "
                          f"{start}, {stop}, {every}")


def _selected(items: Iterable[Any], start: int, stop: int | None,
              every: int) -> Iterator[tuple[int, Any]]:
    """``(index, item)`` for the indices of ``range(start, stop, every)``, lazily."""
    for i, item in enumerate(items):
        if stop is not None and i >= stop:
            return
        if i >= start and (i - start) % every == 0:
            yield i, item


def frame_stamps(path: str | os.PathLike[str], topic: str, *, start: int = 0,
                 stop: int | None = None, every: int = 1) -> NDArray[np.float64]:
    """The times of the frames :func:`iter_bag_frames` yields, without decoding any pixel.

    For matching poses to frames before the frames are processed (:func:`poses_at`).

    Parameters
    ----------
    path : path-like
        The bag.
    topic : str
        Its image topic.
    start, stop, every : int
        Frame selection, as for :func:`iter_bag_frames`.

    Returns
    -------
    (N,) float array
        Seconds, one per selected frame, in order.

    Raises
    ------
    InputImageError
        As :func:`iter_bag_frames` (the bag or the topic).
    ConfigError
        On a bad selection.
    """
    _check_selection(start, stop, every)
    path = Path(path)
    with _open_bag(path) as reader:
        conns = _connections(reader, path, topic, IMAGE_MSGTYPES)
        stream = _selected(_raw_messages(reader, path, conns), start, stop, every)
        return np.array([_frame_stamp(reader, path, i, c, t, raw) for i, (c, t, raw) in stream],
                        dtype=np.float64)


def _frame_stamp(reader: AnyReader, path: Path, i: int, conn: Connection, t_ns: int,
                 raw: bytes) -> float:
    """A frame's time; the log time for a message that does not deserialize.

    That frame's error comes from :func:`iter_bag_frames`, which times it the same way.
    """
    try:
        return _stamp_s(_deserialize(reader, raw, conn.msgtype, f"{path}#{i:06d}").header, t_ns)
    except InputImageError:
        return t_ns * 1e-9


def iter_bag_frames(path: str | os.PathLike[str], topic: str, *, limits: ImageLimits | None = None,
                    start: int = 0, stop: int | None = None, every: int = 1,
                    on_error: Literal["warn", "raise", "keep"] = "warn") -> Iterator[BagFrame]:
    """Yield the frames of an image topic lazily, decoded to RGB, with their times.

    The bag and the topic are checked when this is called; the frames are read and decoded one
    at a time as the iterator is consumed, so a long bag never sits in memory. ``rgb8`` is
    copied as it is, ``bgr8`` and ``mono8`` are converted with ``cv2.cvtColor``; a
    ``CompressedImage`` is sized from its header (:func:`image_header_size`) and checked against
    ``limits`` before ``cv2.imdecode`` (a ``format`` ending in ``compressed rgb8`` holds RGB
    already and is not swapped).

    Parameters
    ----------
    path : path-like
        The bag (see :func:`bag_topics`).
    topic : str
        A ``sensor_msgs/Image`` or ``CompressedImage`` topic (:func:`choose_image_topic`).
    limits : ImageLimits, optional
        Largest frame decoded; default :class:`ImageLimits` ``()``.
    start, stop, every : int
        Read frames ``start, start + every, ...`` before ``stop`` (message indices on the topic,
        0-based; ``stop`` None: to the end).
    on_error : {"warn", "raise", "keep"}
        A frame that cannot be decoded: ``"warn"`` issues a :class:`LasercalWarning` and yields
        it with ``image=None`` and ``error`` set; ``"keep"`` yields it so without a warning
        (laser-off twins, whose loss :func:`pair_by_stamp` reports); ``"raise"`` raises
        :class:`InputImageError`.

    Returns
    -------
    iterator of BagFrame

    Raises
    ------
    InputImageError
        When the path is not a readable bag, has no such topic (the message lists its topics)
        or the topic is not an image topic (now); when the bag turns out damaged while reading,
        or a frame cannot be decoded with ``on_error="raise"`` (while iterating).
    ConfigError
        On a bad selection or ``on_error``.
    """
    _check_selection(start, stop, every)
    if on_error not in ("warn", "raise", "keep"):
        raise ConfigError(f"on_error: expected 'warn', 'raise' or 'keep', got {on_error!r}")
    path = Path(path)
    with _open_bag(path) as reader:  # refuse a bad bag or topic now, not at the first frame
        _connections(reader, path, topic, IMAGE_MSGTYPES)
    return _frames(path, topic, limits or ImageLimits(), start, stop, every, on_error)


def _frames(path: Path, topic: str, limits: ImageLimits, start: int, stop: int | None,
            every: int, on_error: str) -> Iterator[BagFrame]:
    with _open_bag(path) as reader:
        conns = _connections(reader, path, topic, IMAGE_MSGTYPES)
        for i, (conn, t_ns, raw) in _selected(_raw_messages(reader, path, conns), start, stop,
                                              every):
            name, stamp = f"{path}#{i:06d}", t_ns * 1e-9
            try:
                msg = _deserialize(reader, raw, conn.msgtype, name)
                stamp = _stamp_s(msg.header, t_ns)
                image = _decode(msg, conn.msgtype, name, limits)
            except InputImageError as err:
                if on_error == "raise":
                    raise
                if on_error == "warn":
                    warnings.warn(f"{err}; skipped", LasercalWarning, stacklevel=2)
                yield BagFrame(name, i, stamp, t_ns * 1e-9, None, str(err))
                continue
            yield BagFrame(name, i, stamp, t_ns * 1e-9, image)


def _decode(msg: Any, msgtype: str, name: str, limits: ImageLimits) -> NDArray[np.uint8]:
    if msgtype == "sensor_msgs/msg/CompressedImage":
        return _decode_compressed(msg, name, limits)
    return _decode_raw(msg, name, limits)


def _decode_raw(msg: Any, name: str, limits: ImageLimits) -> NDArray[np.uint8]:
    """A ``sensor_msgs/Image`` as RGB: rows cut to ``width`` (``step`` may pad them)."""
    enc, w, h, step = str(msg.encoding), int(msg.width), int(msg.height), int(msg.step)
    channels = _RAW_CHANNELS.get(enc)
    if channels is None:
        raise InputImageError(f"{name}: unsupported encoding {enc!r} (lasercal reads "
                              f"{', '.join(_RAW_CHANNELS)}, and CompressedImage JPEG or PNG)")
    if w < 1 or h < 1:
        raise InputImageError(f"{name}: empty image ({w}x{h})")
    limits.check(name, w, h)
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < w * channels:
        raise InputImageError(f"{name}: step {step} is shorter than a row of {w} {enc} pixels")
    if data.size < step * h:
        raise InputImageError(f"{name}: truncated image data: {data.size} bytes where "
                              f"{w}x{h} {enc} needs {step * h}")
    rows = data[:step * h].reshape(h, step)[:, :w * channels].reshape(h, w, channels)
    if enc == "bgr8":
        return np.asarray(cv2.cvtColor(rows, cv2.COLOR_BGR2RGB), dtype=np.uint8)
    if enc == "mono8":
        return np.asarray(cv2.cvtColor(rows[:, :, 0], cv2.COLOR_GRAY2RGB), dtype=np.uint8)
    return rows.copy()  # rgb8: a fresh C-contiguous array, as load_image returns


def _decode_compressed(msg: Any, name: str, limits: ImageLimits) -> NDArray[np.uint8]:
    """A ``sensor_msgs/CompressedImage`` as RGB, its size checked before decoding."""
    fmt = str(msg.format)
    data = np.asarray(msg.data, dtype=np.uint8)
    try:
        size = image_header_size(data.tobytes())
    except InputImageError as err:
        raise InputImageError(f"{name}: {err}") from None
    if size is None:
        raise InputImageError(f"{name}: compressed format {fmt!r} is not JPEG or PNG data")
    limits.check(name, *size)
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR)
    if bgr is None:
        raise InputImageError(f"{name}: cannot decode the {fmt!r} data (truncated or corrupt)")
    if fmt.replace(" ", "").endswith("compressedrgb8"):
        return np.asarray(bgr, dtype=np.uint8)  # encoded from RGB memory: decodes to RGB
    return np.asarray(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), dtype=np.uint8)


def _yaw(q: Any) -> float:
    """Heading (rotation about z) of a unit quaternion, radians."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def read_odometry(path: str | os.PathLike[str], topic: str) -> Poses:
    """Read ``nav_msgs/Odometry`` as planar poses in the odometry frame.

    Each message gives ``t`` (its header stamp, or log time when that is zero), ``x, y`` (the
    pose's position) and ``theta`` (the heading of its orientation quaternion). The odometry
    frame (``header.frame_id``, usually ``odom``; REP-105) is lasercal's world frame W. Messages
    are sorted by time; a stamp seen before is dropped (the first message with it is kept).

    Parameters
    ----------
    path : path-like
        The bag.
    topic : str
        A ``nav_msgs/Odometry`` topic.

    Returns
    -------
    Poses
        ``frame`` numbers the odometry messages (0-based, in time order).

    Raises
    ------
    InputImageError
        When the bag is unreadable, or has no such topic or it is of another type.
    PoseFileError
        When the topic has no message, or a pose is not finite.
    """
    path = Path(path)
    with _open_bag(path) as reader:
        stream = _messages(reader, path, _connections(reader, path, topic, (_ODOMETRY,)), topic)
        rows = [(_stamp_s(m.header, t), float(m.pose.pose.position.x),
                 float(m.pose.pose.position.y), _yaw(m.pose.pose.orientation))
                for _, t, m in stream]
    if not rows:
        raise PoseFileError(f"{path}: topic {topic} has no odometry message")
    a = np.array(rows, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise PoseFileError(f"{path}: topic {topic} has a pose that is not finite")
    a = a[np.argsort(a[:, 0], kind="stable")]
    a = a[np.concatenate([[True], np.diff(a[:, 0]) > 0])]
    return Poses(frame=np.arange(len(a), dtype=np.int64), t=a[:, 0], x=a[:, 1], y=a[:, 2],
                 theta=a[:, 3])


def poses_at(stamps: ArrayLike, odometry: Poses, *, tolerance_s: float = 0.1,
             max_gap_s: float = 1.0, source: str = "odometry") -> Poses:
    """Robot poses at the frame times, interpolated in the odometry.

    ``x`` and ``y`` are interpolated linearly in time, ``theta`` linearly after unwrapping (so
    a turn through +-pi interpolates the short way) and wrapped to ``(-pi, pi]`` again. A frame
    within ``tolerance_s`` of an odometry sample is always covered (past either end it takes
    the end pose); one between two samples further apart than ``max_gap_s``, or outside the
    odometry's time span, is refused: its pose would be a guess.

    Parameters
    ----------
    stamps : (N,) float array
        Frame times, seconds (:func:`frame_stamps`, or ``BagFrame.stamp_s``).
    odometry : Poses
        Time-ordered poses (:func:`read_odometry`, or a pose file's ``t``).
    tolerance_s : float
        How far from the nearest odometry sample a frame may lie, seconds.
    max_gap_s : float
        Longest stretch without odometry interpolated across, seconds.
    source : str
        The odometry's name, for messages (``run.bag /odom``).

    Returns
    -------
    Poses
        ``frame`` is ``0..N-1`` (the frames' positions in ``stamps``: the frame index
        :func:`lasercal.sensing.reconstruct.reconstruct` matches), ``t`` the stamps.

    Raises
    ------
    PoseFileError
        When a frame is not covered (naming the count, the first frame and the span).
    ConfigError
        When ``stamps`` is not 1-D and finite, or a tolerance is negative.

    Examples
    --------
    >>> odo = Poses(frame=np.arange(2), t=np.array([0.0, 1.0]), x=np.array([0.0, 1.0]),
    ...             y=np.zeros(2), theta=np.array([3.0, -3.0]))
    >>> p = poses_at([0.5], odo)
    >>> float(p.x[0]), round(float(p.theta[0]), 6)
    (0.5, 3.141593)
    """
    s = np.asarray(stamps, dtype=np.float64)
    if s.ndim != 1 or not np.all(np.isfinite(s)):
        raise ConfigError(f"stamps: expected a 1-D array of finite times, got shape {s.shape}")
    if not (tolerance_s >= 0 and max_gap_s >= 0):
        raise ConfigError(f"tolerance_s, max_gap_s: expected >= 0, got {tolerance_s}, "
                          f"{max_gap_s}")
    t = odometry.t
    if t.size == 0:
        raise PoseFileError(f"{source}: no poses")
    _refuse_uncovered(s, t, tolerance_s, max_gap_s, source)
    theta = wrap_angle(np.interp(s, t, np.unwrap(odometry.theta)))
    return Poses(frame=np.arange(s.size, dtype=np.int64), t=s, x=np.interp(s, t, odometry.x),
                 y=np.interp(s, t, odometry.y), theta=np.asarray(theta, dtype=np.float64))


def _refuse_uncovered(s: NDArray[np.float64], t: NDArray[np.float64], tol: float, gap: float,
                      source: str) -> None:
    """PoseFileError unless each frame time is near a sample or inside a short stretch."""
    right = np.searchsorted(t, s)
    lo, hi = np.clip(right - 1, 0, t.size - 1), np.clip(right, 0, t.size - 1)
    near = np.minimum(np.abs(s - t[lo]), np.abs(s - t[hi])) <= tol
    inside = (s >= t[lo]) & (s <= t[hi]) & (t[hi] - t[lo] <= gap)
    bad = np.flatnonzero(~(near | inside))
    if bad.size:
        i = int(bad[0])
        raise PoseFileError(
            f"{source}: {bad.size} frame(s) have no odometry within {tol:g} s and lie outside "
            f"its span {t[0]:.3f}..{t[-1]:.3f} s or in a gap over {gap:g} s (first: frame {i} "
            f"at {s[i]:.3f} s); select the frames the odometry covers (--start/--stop)")


@dataclass(frozen=True, eq=False)
class Twists:
    """Velocity commands recorded on a ``cmd_vel`` topic, in time order.

    Attributes
    ----------
    t : (N,) float array
        Seconds: a ``TwistStamped``'s header stamp, else (``Twist`` has no header, or a zero
        stamp) the time the message was logged.
    v : (N,) float array
        Forward speed, m/s (``linear.x``), robot frame.
    omega : (N,) float array
        Turn rate, rad/s, counter-clockwise positive (``angular.z``).
    """

    t: NDArray[np.float64]
    v: NDArray[np.float64]
    omega: NDArray[np.float64]


def choose_twist_topic(topics: Sequence[TopicInfo], requested: str | None, *,
                       bag: str | os.PathLike[str] = "bag") -> str | None:
    """Pick the recorded velocity commands: the topic requested, else the bag's only one.

    Parameters
    ----------
    topics : sequence of TopicInfo
        From :func:`bag_topics`.
    requested : str or None
        The topic asked for (``--cmd-vel-topic``); None: choose.
    bag : path-like
        The bag, for messages.

    Returns
    -------
    str or None
        The topic; None when none was requested and the bag has no ``Twist`` or
        ``TwistStamped`` topic, or several and none is called ``/cmd_vel`` (a warning lists
        them: a guess among several could compare against the wrong controller).

    Raises
    ------
    InputImageError
        When the requested topic is absent or of another type (listing the Twist topics).

    Examples
    --------
    >>> choose_twist_topic([TopicInfo("/cmd_vel", "geometry_msgs/msg/Twist", 9)], None)
    '/cmd_vel'
    """
    twists = [t for t in topics if t.msgtype in TWIST_MSGTYPES]
    if requested is not None:
        hit = [t for t in topics if t.name == requested]
        if not hit or hit[0].msgtype not in TWIST_MSGTYPES:
            found = "no such topic" if not hit else f"it is {hit[0].msgtype}"
            raise InputImageError(f"{bag}: topic {requested}: {found}, expected "
                                  f"geometry_msgs/Twist or TwistStamped; its Twist topics: "
                                  f"{_listing(twists)}")
        return requested
    if len(twists) == 1:
        return twists[0].name
    named = [t.name for t in twists if t.name == "/cmd_vel"]
    if named:
        return named[0]
    if twists:
        warnings.warn(f"{bag}: several Twist topics ({_listing(twists)}); the commands are not "
                      "compared (choose one with --cmd-vel-topic)", LasercalWarning,
                      stacklevel=2)
    return None


def read_twists(path: str | os.PathLike[str], topic: str) -> Twists:
    """Read a ``geometry_msgs/Twist`` or ``TwistStamped`` topic (a robot's ``cmd_vel``).

    Parameters
    ----------
    path : path-like
        The bag.
    topic : str
        The topic.

    Returns
    -------
    Twists
        Sorted by time (stable: messages logged with one time keep their order).

    Raises
    ------
    InputImageError
        When the bag is unreadable, has no such topic or it is of another type.
    PoseFileError
        When the topic has no message or a value that is not finite.
    """
    path = Path(path)
    with _open_bag(path) as reader:
        stream = _messages(reader, path, _connections(reader, path, topic, TWIST_MSGTYPES),
                           topic)
        rows = []
        for _, t_ns, m in stream:
            stamped = hasattr(m, "twist")
            tw = m.twist if stamped else m
            # a log time is converted as a stamp is, so equal times compare equal
            t = _stamp_s(m.header, t_ns) if stamped else t_ns // 10**9 + t_ns % 10**9 * 1e-9
            rows.append((t, float(tw.linear.x), float(tw.angular.z)))
    if not rows:
        raise PoseFileError(f"{path}: topic {topic} has no Twist message")
    a = np.array(rows, dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise PoseFileError(f"{path}: topic {topic} has a command that is not finite")
    a = a[np.argsort(a[:, 0], kind="stable")]
    return Twists(t=a[:, 0], v=a[:, 1], omega=a[:, 2])


def twist_at(stamps: ArrayLike, twists: Twists, *,
             max_age_s: float = 0.5) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The recorded command in force at each frame time: the latest one, if recent enough.

    A velocity command holds until the next arrives, so a frame's command is the last message
    at or before its time; one older than ``max_age_s`` no longer drives the robot (a base
    controller stops without fresh commands: ROS 2's ``diff_drive_controller`` after 0.5 s by
    default), and a frame before the first command has none.

    Parameters
    ----------
    stamps : (N,) float array
        Frame times, seconds.
    twists : Twists
        From :func:`read_twists`.
    max_age_s : float
        Oldest command still in force, seconds.

    Returns
    -------
    v, omega : (N,) float arrays
        m/s and rad/s; NaN where no command was in force.

    Raises
    ------
    ConfigError
        When ``stamps`` is not 1-D and finite or ``max_age_s`` is negative.

    Examples
    --------
    >>> tw = Twists(t=np.array([0.0, 1.0]), v=np.array([0.1, 0.2]), omega=np.zeros(2))
    >>> v, _ = twist_at([-0.1, 0.5, 1.2, 2.0], tw)
    >>> v.tolist()
    [nan, 0.1, 0.2, nan]
    """
    s = np.asarray(stamps, dtype=np.float64)
    if s.ndim != 1 or not np.all(np.isfinite(s)):
        raise ConfigError(f"stamps: expected a 1-D array of finite times, got shape {s.shape}")
    if not max_age_s >= 0:
        raise ConfigError(f"max_age_s: expected >= 0, got {max_age_s}")
    j = np.searchsorted(twists.t, s, side="right") - 1
    ok = (j >= 0) & (s - twists.t[np.clip(j, 0, None)] <= max_age_s)
    jj = np.clip(j, 0, None)
    return (np.where(ok, twists.v[jj], np.nan), np.where(ok, twists.omega[jj], np.nan))

def read_camera_info(path: str | os.PathLike[str], topic: str) -> Camera:
    """The camera described by the first ``sensor_msgs/CameraInfo`` message of a topic.

    Parameters
    ----------
    path : path-like
        The bag.
    topic : str
        A ``sensor_msgs/CameraInfo`` topic.

    Returns
    -------
    Camera
        ``K``, ``dist`` (``D``), ``width``, ``height``; ``plumb_bob`` and
        ``rational_polynomial`` give a pinhole lens, ``equidistant`` a fisheye lens.

    Raises
    ------
    InputImageError
        When the bag is unreadable, has no such topic or message, or the camera_info is
        uncalibrated (K all zero), of another distortion model or malformed.
    """
    path = Path(path)
    with _open_bag(path) as reader:
        conns = _connections(reader, path, topic, (_CAMERA_INFO,))
        stream = _messages(reader, path, conns, topic)
        msg = next((m for _, _, m in stream), None)
    where = f"{path} {topic}"
    if msg is None:
        raise InputImageError(f"{where}: no camera_info message")
    # ROS 2 spells the fields k and d, ROS 1 K and D
    K = np.asarray(msg.k if hasattr(msg, "k") else msg.K, dtype=np.float64)
    D = np.asarray(msg.d if hasattr(msg, "d") else msg.D, dtype=np.float64)
    model = str(msg.distortion_model)
    if not np.any(K):
        raise InputImageError(f"{where}: the camera is uncalibrated (K is all zero)")
    if model not in _DISTORTION:
        raise InputImageError(f"{where}: distortion_model {model!r} is not one of "
                              f"{', '.join(_DISTORTION)}")
    lens, n = _DISTORTION[model]
    if D.size > n:
        raise InputImageError(f"{where}: {model} has {n} coefficients, D has {D.size}")
    try:
        return Camera(K=K.reshape(3, 3), dist=np.concatenate([D, np.zeros(n - D.size)]),
                      width=int(msg.width), height=int(msg.height), name=topic,
                      lens_model=lens)
    except ConfigError as err:
        raise InputImageError(f"{where}: {err}") from None


def choose_camera_info_topic(topics: Sequence[TopicInfo], requested: str | None,
                             image_topic: str, *,
                             bag: str | os.PathLike[str] = "bag") -> str | None:
    """Pick the camera_info to check the rig against: the one requested, else the image's.

    ROS drivers publish ``camera_info`` beside the image (``/cam/image_raw`` and
    ``/cam/camera_info``); an image_transport topic (``/cam/image_raw/compressed``) has it one
    level up. Without a request, the bag's ``CameraInfo`` topics in those namespaces are the
    candidates, and exactly one is taken; none, or several, give None (nothing checked).

    Parameters
    ----------
    topics : sequence of TopicInfo
        From :func:`bag_topics`.
    requested : str or None
        The topic asked for (``--camera-info-topic``).
    image_topic : str
        The frames' topic.
    bag : path-like
        The bag, for messages.

    Returns
    -------
    str or None

    Raises
    ------
    InputImageError
        When the requested topic is absent or not a ``sensor_msgs/CameraInfo`` topic.

    Examples
    --------
    >>> ts = [TopicInfo("/cam/camera_info", "sensor_msgs/msg/CameraInfo", 1),
    ...       TopicInfo("/other/camera_info", "sensor_msgs/msg/CameraInfo", 1)]
    >>> choose_camera_info_topic(ts, None, "/cam/image_raw/compressed")
    '/cam/camera_info'
    """
    infos = [t for t in topics if t.msgtype == _CAMERA_INFO]
    if requested is not None:
        hit = [t for t in topics if t.name == requested]
        if not hit or hit[0].msgtype != _CAMERA_INFO:
            found = "no such topic" if not hit else f"it is {hit[0].msgtype}"
            raise InputImageError(f"{bag}: topic {requested}: {found}, expected "
                                  f"sensor_msgs/CameraInfo; its CameraInfo topics: "
                                  f"{_listing(infos)}")
        return requested
    ns = image_topic.rsplit("/", 1)[0]
    near = {ns, ns.rsplit("/", 1)[0]}
    beside = [t.name for t in infos if t.name.rsplit("/", 1)[0] in near]
    return beside[0] if len(beside) == 1 else None


def check_camera_info(info: Camera, rig: Camera, *, tol_px: float = 0.5,
                      source: str = "camera_info") -> float:
    """Refuse a recorded camera_info that disagrees with the rig's camera.

    The two must have the same image size and lens model, and map every ray to pixels at most
    ``tol_px`` apart: rays through a 9 x 7 grid of the rig's pixels (corner pixels included) are
    projected with the camera_info's model. Comparing pixels, not coefficients, tolerates
    coefficients that trade off against each other and the rounding of a rewritten file.

    Parameters
    ----------
    info : Camera
        From :func:`read_camera_info`.
    rig : Camera
        The rig's camera.
    tol_px : float
        Largest pixel disagreement accepted.
    source : str
        What ``info`` came from, for the message.

    Returns
    -------
    float
        The largest pixel disagreement found (at most ``tol_px``).

    Raises
    ------
    RigFileError
        One line naming the first disagreement: size, lens model, or the largest pixel
        difference, where it is, and the intrinsics of both.
    """
    if (info.width, info.height) != (rig.width, rig.height):
        raise RigFileError(f"{source}: image size {info.width}x{info.height}, the rig's camera "
                           f"is {rig.width}x{rig.height}; is the rig file for this camera?")
    if info.lens_model != rig.lens_model:
        raise RigFileError(f"{source}: {info.distortion_model} lens model, the rig's camera has "
                           f"{rig.distortion_model}")
    u = np.linspace(0.0, rig.width - 1.0, 9)
    v = np.linspace(0.0, rig.height - 1.0, 7)
    uv = np.stack(np.meshgrid(u, v), axis=-1).reshape(-1, 2)
    miss = np.linalg.norm(info.project(rig.rays(uv)) - uv, axis=1)
    k = int(np.argmax(miss))
    if miss[k] > tol_px:
        raise RigFileError(
            f"{source}: the camera model differs from the rig's by up to {miss[k]:.2f} px (at "
            f"u={uv[k, 0]:.0f}, v={uv[k, 1]:.0f}; tolerance {tol_px:g} px): fx, fy, cx, cy "
            f"{_intrinsics(info)} vs the rig's {_intrinsics(rig)}, dist "
            f"{np.round(info.dist, 4).tolist()} vs {np.round(rig.dist, 4).tolist()}")
    return float(miss[k])


def _intrinsics(cam: Camera) -> str:
    return "/".join(f"{x:.1f}" for x in (cam.fx, cam.fy, cam.cx, cam.cy))


def _laser_gain(a: NDArray[np.uint8], b: NDArray[np.uint8]) -> float:
    """How much light ``a`` has over ``b`` along a stripe line.

    The median over scan lines of each line's largest gain; the larger of the column-wise
    (horizontal stripe) and row-wise (vertical stripe) readings.
    """
    gain = np.clip(a.astype(np.int16) - b.astype(np.int16), 0, None).max(axis=2)
    return float(max(np.median(gain.max(axis=0)), np.median(gain.max(axis=1))))


def pair_alternate(frames: Iterable[BagFrame], *, min_ratio: float = 1.5) -> Iterator[BagFrame]:
    """Pair consecutive frames of a laser switched on and off frame by frame.

    Frames are taken two at a time in order, ``(0, 1), (2, 3), ...``, and each pair yields one
    frame: the laser-on image with its laser-off twin in ``off``. Which of the two is on is
    decided by brightness, not by position, so either phase works: the laser adds light along
    a line crossing the whole image, so ``on - off`` has a large gain in nearly every column
    (or row, for a vertical stripe), while what moved between the frames gains and loses light
    about equally in both orders. The frame with the larger median line gain is on. A pair
    whose two gains are within ``min_ratio`` of each other (no stripe in view, or a dropped
    frame that paired two alike) keeps the previous pair's phase (the first frame on, at the
    start).

    Parameters
    ----------
    frames : iterable of BagFrame
        Consecutive frames (``every=1``; select pairs after pairing, e.g. with
        ``itertools.islice``).
    min_ratio : float
        How many times larger one frame's gain must be to decide the phase.

    Yields
    ------
    BagFrame
        Named, numbered and timed as its laser-on frame, with ``off`` set; an error frame when
        either of the pair could not be decoded, or for a last frame without a partner.

    Raises
    ------
    ConfigError
        When ``min_ratio < 1``.
    """
    if not min_ratio >= 1:
        raise ConfigError(f"min_ratio: expected >= 1, got {min_ratio}")
    second_on = False
    it = iter(frames)
    for first in it:
        second = next(it, None)
        if second is None:
            yield BagFrame(first.name, first.index, first.stamp_s, first.log_time_s, None,
                           f"{first.name}: last frame has no partner for --twin alternate")
            return
        if first.image is None or second.image is None:
            bad = first if first.image is None else second
            yield BagFrame(first.name, first.index, first.stamp_s, first.log_time_s, None,
                           bad.error or f"{bad.name}: unreadable")
            continue
        g_first, g_second = _laser_gain(first.image, second.image), _laser_gain(
            second.image, first.image)
        if max(g_first, g_second) >= min_ratio * min(g_first, g_second) and g_first != g_second:
            second_on = g_second > g_first
        on, off = (second, first) if second_on else (first, second)
        yield BagFrame(on.name, on.index, on.stamp_s, on.log_time_s, on.image, off=off.image)

def frame_period(stamps: ArrayLike) -> float | None:
    """The frame period of a stream: the median interval between its frame times.

    Parameters
    ----------
    stamps : (N,) float array
        Seconds, in order.

    Returns
    -------
    float or None
        Seconds; None with fewer than two frames or no positive interval.

    Examples
    --------
    >>> frame_period([0.0, 0.1, 0.2, 0.5])
    0.1
    """
    d = np.diff(np.asarray(stamps, dtype=np.float64))
    d = d[d > 0]
    return round(float(np.median(d)), 9) if d.size else None


def pair_by_stamp(frames: Iterable[BagFrame], twins: Iterable[BagFrame], *,
                  max_offset_s: float, source: str = "twin topic") -> Iterator[BagFrame]:
    """Pair each frame with the laser-off twin nearest in time, within ``max_offset_s``.

    Both streams are read once, in time order, holding only the twins within reach of the
    current frame. A frame with no twin within ``max_offset_s`` (none recorded near it, or it
    failed to decode) is yielded without one, and when the frames are exhausted one
    :class:`LasercalWarning` names them: it is used unsubtracted, as a frame of a file
    sequence without its twin is.

    Parameters
    ----------
    frames : iterable of BagFrame
        The laser-on frames, by increasing ``stamp_s``.
    twins : iterable of BagFrame
        The laser-off frames, by increasing ``stamp_s`` (error frames are never a twin).
    max_offset_s : float
        Largest time between a frame and its twin, seconds (half a frame period, say).
    source : str
        The twins' topic, for the warning.

    Yields
    ------
    BagFrame
        Each frame, with ``off`` set when paired.

    Raises
    ------
    ConfigError
        When ``max_offset_s`` is negative or not a number.
    """
    if not max_offset_s >= 0:
        raise ConfigError(f"max_offset_s: expected >= 0, got {max_offset_s}")
    return _paired_by_stamp(frames, iter(twins), max_offset_s, source)


def _paired_by_stamp(frames: Iterable[BagFrame], twins: Iterator[BagFrame], tol: float,
                     source: str) -> Iterator[BagFrame]:
    window: deque[BagFrame] = deque()   # twins from stamp - tol on, and one beyond stamp + tol
    ahead: BagFrame | None = None
    unpaired: list[str] = []
    for f in frames:
        while ahead is None or ahead.stamp_s <= f.stamp_s + tol:
            if ahead is not None:
                window.append(ahead)
            ahead = next(twins, None)
            if ahead is None:
                break
        while window and window[0].stamp_s < f.stamp_s - tol:
            window.popleft()
        near = [w for w in window if w.image is not None and abs(w.stamp_s - f.stamp_s) <= tol]
        if f.image is not None and not near:
            unpaired.append(f.name)
        if f.image is None or not near:
            yield f
            continue
        twin = min(near, key=lambda w: abs(w.stamp_s - f.stamp_s))
        yield BagFrame(f.name, f.index, f.stamp_s, f.log_time_s, f.image, off=twin.image)
    if unpaired:
        shown = ", ".join(unpaired[:5]) + (f" and {len(unpaired) - 5} more"
                                            if len(unpaired) > 5 else "")
        warnings.warn(f"{len(unpaired)} frame(s) have no laser-off twin on {source} within "
                      f"{tol:g} s: {shown}; used unsubtracted", LasercalWarning, stacklevel=2)
