"""Options the commands share: the frame pipeline's, output folders', quiet and JSON output.

Each option is defined once here, help text included, so the commands cannot drift apart; the
defaults stay in each command's signature (typer takes them from there). Flags get an empty
metavar: ``--help`` shows no ``<bool>`` for them.

``--strict`` and the rule "no usable frame, no output" are here too (:func:`check_strict`,
:func:`refuse_no_frame`), for ``reconstruct`` and ``navigate`` alike.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any, Literal

import typer

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator
    from contextlib import AbstractContextManager
    from pathlib import Path

    from lasercal.camera import Camera
    from lasercal.io.bag_in import BagFrame
    from lasercal.io.poses import Poses
    from lasercal.sensing.image_header import ImageLimits
    from lasercal.sensing.images import ImagePlan
    from lasercal.sensing.live import LiveFrames
    from lasercal.sensing.reconstruct import FrameInput

__all__ = ["SKIPPED_EXIT_CODE", "CameraInfoOption", "ColorOption", "CropOption", "DeviceOption",
           "EveryOption", "ForceOption", "FrameSelection", "FrameStream", "JsonOption",
           "LaserFanOption", "MaxMegapixelsOption", "OrientationOption", "PresetOption",
           "QuietOption", "StartOption", "StopOption", "StrictOption", "TopicOption",
           "TwinModeOption", "TwinOffOption", "TwinOnOption", "TwinTopicOption", "TwinsOption",
           "bag_input", "bag_poses", "check_bag_camera", "check_strict", "frame_inputs",
           "image_limits", "recorded_poses", "refuse_no_frame", "require_inputs", "twin_suffixes"]

#: Exit code of a ``--strict`` run that skipped frames (its outputs are written all the same).
SKIPPED_EXIT_CODE = 3

PresetOption = Annotated[str, typer.Option(
    help="Stripe detector: default, fast, paper or steger.")]
OrientationOption = Annotated[str | None, typer.Option(
    help="Stripe orientation: horizontal (a point per image column), vertical (per row) or auto "
    "(chosen per frame). Default: the preset's (horizontal for fast, else auto).")]
ColorOption = Annotated[str, typer.Option(
    help="Laser colour: red, green, blue, white (plain intensity) or auto: the rig's recorded "
    "colour, else chosen on the first frame with a stripe (from the laser-on/off difference "
    "when there are twins, else the image's colours) and printed.")]
CropOption = Annotated[bool, typer.Option(
    "--crop/--no-crop", metavar="", help="Search only the image rows the rig's laser sheet can "
    "reach (below its vanishing line), or the whole frame.")]
TwinOnOption = Annotated[str | None, typer.Option(
    help="Stem suffix of laser-on frames, e.g. _on; with --twin-off, twins are paired by these "
    "suffixes instead of the convention found by name.")]
TwinOffOption = Annotated[str | None, typer.Option(
    help="Stem suffix of laser-off frames, e.g. _off: each is subtracted from its laser-on "
    "twin and is not a frame itself.")]
TwinsOption = Annotated[bool, typer.Option(
    "--twins/--no-twins", metavar="", help="Pair laser-on/off twins by file name: without "
    "--twin-on/--twin-off, NAME_on/NAME_off or NAME-b/NAME-a, whichever pairs files (both: "
    "refused); a frame without a twin while others have one is used unsubtracted, with a "
    "warning. --no-twins reads every file as a laser frame.")]
QuietOption = Annotated[bool, typer.Option(
    "--quiet", "-q", metavar="", help="Print nothing but errors.")]
JsonOption = Annotated[bool, typer.Option("--json", metavar="", help="Print the summary as JSON.")]
LaserFanOption = Annotated[float, typer.Option(
    min=1.0, max=359.0, help="Full fan angle of the simulated laser sheet, degrees: a camera "
    "wider than the fan sees the stripe only within it.")]
ForceOption = Annotated[bool, typer.Option(
    "--force", metavar="", help="Replace the output folder even if lasercal did not write it "
    "(it is not empty and has no .lasercal-run.json).")]
StrictOption = Annotated[bool, typer.Option(
    "--strict", metavar="", help=f"Exit {SKIPPED_EXIT_CODE} if any input frame was unreadable "
    "and skipped (the outputs are still written); without it such a run exits 0 and counts "
    "them in its summary.")]


def twin_suffixes(on: str | None, off: str | None, *,
                  twins: bool = True) -> tuple[str, str] | Literal["auto"] | None:
    """The twin pairing ``--twin-on``/``--twin-off`` and ``--twins/--no-twins`` ask for.

    Parameters
    ----------
    on, off : str or None
        ``--twin-on`` and ``--twin-off``.
    twins : bool
        False for ``--no-twins``.

    Returns
    -------
    (str, str), "auto" or None
        The suffixes given, ``"auto"`` (neither given: the known convention that pairs files)
        or None (``--no-twins``), for :func:`lasercal.sensing.images.plan_images`.

    Raises
    ------
    ConfigError
        If only one of the suffixes is given, or suffixes with ``--no-twins``.
    """
    from lasercal.errors import ConfigError

    if not twins:
        if on is not None or off is not None:
            raise ConfigError("--no-twins with --twin-on/--twin-off: give one or the other")
        return None
    if on is None and off is None:
        return "auto"
    if on is None or off is None:
        raise ConfigError("--twin-on and --twin-off: give both (for example --twin-on _on "
                          "--twin-off _off)")
    return on, off


def refuse_no_frame(n_frames: int, n_skipped: int, first_error: str | None) -> None:
    """Refuse a run in which no frame could be read: it has nothing to write.

    Parameters
    ----------
    n_frames : int
        Input frames, skipped ones included.
    n_skipped : int
        Unreadable ones among them.
    first_error : str or None
        Why the first one was skipped.

    Raises
    ------
    InputImageError
        If no frame was usable (including when the inputs hold no frame at all).
    """
    from lasercal.errors import InputImageError

    if n_frames == 0:
        raise InputImageError("no frame in the inputs (an empty or unreadable video?); nothing "
                              "written")
    if n_skipped == n_frames:
        raise InputImageError(f"no usable frame: all {n_frames} input frame(s) were unreadable "
                              f"(first: {first_error}); nothing written")


def check_strict(strict: bool, n_skipped: int, n_frames: int) -> None:
    """With ``--strict``, end a run that skipped frames with exit :data:`SKIPPED_EXIT_CODE`.

    Call it after the outputs are written and the summary printed.

    Parameters
    ----------
    strict : bool
        The ``--strict`` flag.
    n_skipped, n_frames : int
        Skipped and all input frames.
    """
    from lasercal.cli._common import die

    if strict and n_skipped:
        die(f"--strict: {n_skipped} of {n_frames} input frame(s) skipped (unreadable); the "
            "outputs were written", code=SKIPPED_EXIT_CODE)


MaxMegapixelsOption = Annotated[float, typer.Option(
    min=0.01, max=2000.0, help="Largest frame decoded, megapixels (checked from the file header "
    "before decoding; at most 20000 px a side). Raise it for genuine large images.")]


def image_limits(max_megapixels: float) -> ImageLimits:
    """The :class:`lasercal.sensing.image_header.ImageLimits` of ``--max-megapixels``.

    Parameters
    ----------
    max_megapixels : float
        The option's value.

    Returns
    -------
    ImageLimits
    """
    from lasercal.sensing.image_header import ImageLimits

    return ImageLimits(max_pixels=round(max_megapixels * 1e6))


class _MissingInputs(typer.BadParameter):
    """No input frames and no ``--device``: click's own wording for a missing argument."""

    def format_message(self) -> str:
        return f"Missing argument '{self.param_hint}': give the input frames, or --device"


def require_inputs(ctx: typer.Context, param: typer.CallbackParam,
                   value: list[str] | None) -> list[str]:
    """The input frames argument's callback: required unless ``--device`` is given.

    Declared first among a command's parameters, it is checked before the options a bare
    command also lacks, so ``lasercal reconstruct`` alone says what it said before
    ``--device`` existed: the argument is missing.

    Parameters
    ----------
    ctx : typer.Context
    param : typer.CallbackParam
    value : list of str or None
        The inputs given.

    Returns
    -------
    list of str

    Raises
    ------
    typer.BadParameter
        When neither inputs nor ``--device`` are given.
    """
    if not value and ctx.params.get("device") is None:
        raise _MissingInputs("", ctx=ctx,
                             param_hint=f"{(param.name or 'inputs').upper()}...")
    return list(value or [])


TopicOption = Annotated[str | None, typer.Option(
    help="Image topic of a ROS bag or MCAP input (sensor_msgs/Image or CompressedImage); "
    "default: the bag's only image topic.")]
StartOption = Annotated[int, typer.Option(min=0, help="First frame read (0-based).")]
StopOption = Annotated[int | None, typer.Option(
    min=1, help="Stop before this frame (default: the last).")]
EveryOption = Annotated[int, typer.Option(min=1, help="Read every N-th frame.")]
DeviceOption = Annotated[str | None, typer.Option(
    help="Read a live camera instead of input files: its index (0) or device (/dev/video0), "
    "or a video file or stream URL played at its own frame rate as a camera delivers it. "
    "Frames are processed as they arrive, the latest winning when processing falls behind "
    "(the summary counts those dropped); Ctrl-C ends the run and writes the outputs.")]
TwinTopicOption = Annotated[str | None, typer.Option(
    help="Laser-off images of a ROS bag input on this topic: each frame is paired with the one "
    "nearest in time within half a frame period (those without one are named in a warning "
    "and used unsubtracted).")]
TwinModeOption = Annotated[str | None, typer.Option(
    "--twin", help="alternate: a bag input's laser was switched on and off frame by frame; "
    "frames are paired (0, 1), (2, 3), ..., the one with the stripe is laser-on. --start, "
    "--stop and --every then count pairs.")]
CameraInfoOption = Annotated[str | None, typer.Option(
    help="sensor_msgs/CameraInfo topic of a bag input, checked against the rig's camera (a "
    "mismatch is an error). Default: the CameraInfo topic beside the image topic, when there "
    "is exactly one.")]


@dataclass(frozen=True)
class FrameSelection:
    """Frames a command reads: ``--topic``, ``--start``, ``--stop``, ``--every``, bag twins.

    Attributes
    ----------
    topic : str or None
        A bag's image topic (None: its only one).
    start, stop, every : int, int or None, int
        The frames read: positions ``start, start + every, ...`` before ``stop``, counted
        over all input frames in order (a bag's messages on the topic; pairs with
        ``twin="alternate"``).
    twin_topic : str or None
        A bag's topic of laser-off images (``--twin-topic``).
    twin : str or None
        ``"alternate"`` (``--twin alternate``): the bag's frames alternate laser on and off.
    """

    topic: str | None = None
    start: int = 0
    stop: int | None = None
    every: int = 1
    twin_topic: str | None = None
    twin: str | None = None


def bag_input(inputs: list[str]) -> str | None:
    """The bag among the inputs when the input is one ROS bag or MCAP file, else None.

    Raises
    ------
    InputImageError
        For a bag given together with other inputs.
    """
    from lasercal.errors import InputImageError
    from lasercal.io.bag_in import is_bag

    bags = [p for p in inputs if is_bag(p)]
    if bags and len(inputs) > 1:
        raise InputImageError(f"{bags[0]}: a bag is read alone; give it as the only input")
    return bags[0] if bags else None


class FrameStream:
    """A command's frames, and what is known of the frame being processed.

    Iterating yields :class:`lasercal.sensing.reconstruct.FrameInput` one at a time; while a
    frame is processed (a command's ``on_frame`` hook runs before the next is taken),
    :attr:`position` and :attr:`stamp_s` describe it.

    Attributes
    ----------
    plan : ImagePlan
        The file inputs and their name-paired twins (empty for a bag or a camera).
    bag, topic : str or None
        A bag input and its image topic.
    live : LiveFrames or None
        A live source (``--device``).
    position : int
        Input position of the frame taken last (0-based, unreadable frames included): a pose
        file's ``frame``; -1 before the first.
    stamp_s : float or None
        Its time, seconds, when the source records one (a bag's header stamp, a camera's
        arrival time).
    n_twinned : int
        Frames taken so far that came with a laser-off twin.
    """

    def __init__(self, plan: ImagePlan, items: Iterable[tuple[FrameInput, float | None]], *,
                 bag: str | None = None, topic: str | None = None,
                 live: LiveFrames | None = None, twins: str | None = None) -> None:
        self.plan, self.bag, self.topic, self.live = plan, bag, topic, live
        self.position, self.n_twinned = -1, 0
        self.stamp_s: float | None = None
        self._items, self._twins = items, twins

    def __iter__(self) -> Iterator[FrameInput]:
        for position, (item, stamp) in enumerate(self._items):
            self.position, self.stamp_s = position, stamp
            self.n_twinned += item.off is not None
            yield item

    def stop_on_interrupt(self) -> AbstractContextManager[object]:
        """For a live source, Ctrl-C ends the frames (:meth:`LiveFrames.stop_on_interrupt`)."""
        from contextlib import nullcontext

        return nullcontext() if self.live is None else self.live.stop_on_interrupt()

    def live_summary(self) -> dict[str, Any] | None:
        """The live source's account for a summary (None: not live)."""
        if self.live is None:
            return None
        return {"source": self.live.name, "frames_delivered": self.live.delivered,
                "frames_dropped": self.live.dropped, "interrupted": self.live.interrupted}

    def twin_summary(self) -> dict[str, Any]:
        """The twin pairing for a summary's ``"twins"`` (bag twins counted as they came)."""
        if self._twins is None:
            return self.plan.twin_summary()
        return {"convention": self._twins, "mode": "bag", "pairs": self.n_twinned,
                "unpaired": [], "skipped": []}

    def describe(self) -> str:
        """The twin pairing in a few words."""
        if self._twins is None:
            return self.plan.describe()
        n = self.n_twinned
        return f"{self._twins}: {n} pair{'' if n == 1 else 's'}"


def frame_inputs(inputs: list[str], *, twin: tuple[str, str] | Literal["auto"] | None,
                 max_megapixels: float, select: FrameSelection | None = None,
                 device: str | None = None) -> FrameStream:
    """The frames of a command's inputs, as the shared options ask for them.

    The inputs are expanded and the twins paired now, from the file names (a warning names
    what pairs with nothing; call it where the command collects warnings); the frames are
    decoded one by one as the command consumes them
    (:func:`lasercal.sensing.reconstruct.iter_frames`).

    Parameters
    ----------
    inputs : list of str
        Files, folders, globs or videos; empty with ``device``.
    twin : (str, str), "auto" or None
        From :func:`twin_suffixes` (call it first: it checks the options before any work).
    max_megapixels : float
        ``--max-megapixels``.
    select : FrameSelection, optional
        The frames read; a single ROS bag or MCAP input is read from its image topic
        (:func:`lasercal.io.bag_in.iter_bag_frames`), with twins from ``select.twin_topic``
        or alternate frames.
    device : str, optional
        ``--device``: a camera index or device, or a video played as one
        (:func:`lasercal.sensing.live.open_live`); no selection or twins.

    Returns
    -------
    FrameStream

    Raises
    ------
    InputImageError
        When an input matches nothing, or the device cannot be opened.
    ConfigError
        When the twins cannot be paired (two conventions pair files, say), or options do
        not fit the inputs (bag options without a bag, inputs with a device).
    """
    import itertools

    from lasercal.errors import ConfigError
    from lasercal.sensing.images import plan_images
    from lasercal.sensing.reconstruct import iter_frames

    sel = FrameSelection() if select is None else select
    limits = image_limits(max_megapixels)
    if device is not None:
        return _live_stream(inputs, device, sel, limits)
    if not inputs:
        raise ConfigError("no input frames: give image files, folders, videos or a bag, or "
                          "--device")
    if sel.twin not in (None, "alternate"):
        raise ConfigError(f"--twin {sel.twin}: expected alternate")
    bag = bag_input(inputs)
    if bag is not None:
        return _bag_stream(bag, sel, limits)
    for flag, value in (("--topic", sel.topic), ("--twin-topic", sel.twin_topic),
                        ("--twin", sel.twin)):
        if value is not None:
            raise ConfigError(f"{flag} {value}: the inputs are not a ROS bag or MCAP file")
    plan = plan_images(inputs, twin=twin)
    items: Iterable[FrameInput] = iter_frames(plan, limits=limits)
    if (sel.start, sel.stop, sel.every) != (0, None, 1):
        items = itertools.islice(items, sel.start, sel.stop, sel.every)
    return FrameStream(plan, ((item, None) for item in items))


def _live_stream(inputs: list[str], device: str, sel: FrameSelection,
                 limits: ImageLimits) -> FrameStream:
    from lasercal.errors import ConfigError
    from lasercal.sensing.images import ImagePlan
    from lasercal.sensing.live import open_live

    if inputs:
        raise ConfigError(f"--device {device}: give the input frames or --device, not both")
    if sel != FrameSelection():
        raise ConfigError(f"--device {device}: --topic, --start, --stop, --every and bag twins "
                          "apply to recorded inputs, not to a live camera")
    live = open_live(device, limits=limits)
    return FrameStream(ImagePlan(frames=()), ((item, live.last_time_s) for item in live),
                       live=live)


def _bag_stream(bag: str, sel: FrameSelection, limits: ImageLimits) -> FrameStream:
    import itertools

    from lasercal.errors import ConfigError
    from lasercal.io.bag_in import (
        bag_topics,
        choose_image_topic,
        iter_bag_frames,
        pair_alternate,
    )
    from lasercal.sensing.images import ImagePlan

    topic = choose_image_topic(bag_topics(bag), sel.topic, bag=bag)
    frames: Iterable[BagFrame]
    if sel.twin == "alternate":
        if sel.twin_topic is not None:
            raise ConfigError("--twin alternate and --twin-topic: give one source of twins")
        stop = None if sel.stop is None else 2 * sel.stop
        raw = iter_bag_frames(bag, topic, limits=limits, start=2 * sel.start, stop=stop)
        frames, twins = itertools.islice(pair_alternate(raw), 0, None, sel.every), "alternate"
    elif sel.twin_topic is not None:
        frames, twins = _twin_topic_frames(bag, topic, sel, limits)
    else:
        frames, twins = iter_bag_frames(bag, topic, limits=limits, start=sel.start,
                                        stop=sel.stop, every=sel.every), None
    return FrameStream(ImagePlan(frames=()), ((f.to_input(), f.stamp_s) for f in frames),
                       bag=bag, topic=topic, twins=twins)


def _twin_topic_frames(bag: str, topic: str, sel: FrameSelection,
                       limits: ImageLimits) -> tuple[Iterator[BagFrame], str]:
    """The frames of ``topic`` with laser-off twins of ``sel.twin_topic`` nearest in time."""
    from lasercal.errors import ConfigError
    from lasercal.io.bag_in import frame_period, frame_stamps, iter_bag_frames, pair_by_stamp

    twin_topic = sel.twin_topic
    assert twin_topic is not None
    if twin_topic == topic:
        raise ConfigError(f"--twin-topic {twin_topic}: it is the image topic itself")
    off = iter_bag_frames(bag, twin_topic, limits=limits, on_error="keep")
    # half the recorded period (of every frame, not of the --every selection) separates twins
    period = (frame_period(frame_stamps(bag, topic, start=sel.start, stop=sel.stop))
              or frame_period(frame_stamps(bag, twin_topic)))
    tol = float("inf") if period is None else period / 2
    on = iter_bag_frames(bag, topic, limits=limits, start=sel.start, stop=sel.stop,
                         every=sel.every)
    return (pair_by_stamp(on, off, max_offset_s=tol, source=f"{bag} {twin_topic}"),
            f"topic {twin_topic} (nearest stamp within {tol:.4g} s)")


def bag_poses(inputs: list[str], odom_topic: str, select: FrameSelection) -> Poses:
    """The poses of a bag's frames from its odometry topic, at the frame times.

    Parameters
    ----------
    inputs : list of str
        The command's inputs (one bag).
    odom_topic : str
        ``--odom-topic``.
    select : FrameSelection
        The frames read (their times are those interpolated at).

    Returns
    -------
    Poses
        ``frame`` 0, 1, ... for the frames read, in order.

    Raises
    ------
    ConfigError
        When the input is not a bag.
    InputImageError, PoseFileError
        As :func:`lasercal.io.bag_in.read_odometry` and :func:`lasercal.io.bag_in.poses_at`.
    """
    import numpy as np

    from lasercal.errors import ConfigError
    from lasercal.io.bag_in import (
        bag_topics,
        choose_image_topic,
        frame_stamps,
        poses_at,
        read_odometry,
    )
    from lasercal.sensing.image_header import ImageLimits

    bag = bag_input(inputs)
    if bag is None:
        raise ConfigError(f"--odom-topic {odom_topic}: the input is not a ROS bag or MCAP file")
    topic = choose_image_topic(bag_topics(bag), select.topic, bag=bag)
    if select.twin == "alternate":
        # a pair is timed as its laser-on frame, known once the pair is decoded and compared
        stream = _bag_stream(bag, select, ImageLimits())
        stamps = np.array([stream.stamp_s for _ in stream], dtype=np.float64)
    else:
        stamps = frame_stamps(bag, topic, start=select.start, stop=select.stop,
                              every=select.every)
    return poses_at(stamps, read_odometry(bag, odom_topic), source=f"{bag} {odom_topic}")


def recorded_poses(inputs: list[str], poses_file: Path | None, odom_topic: str | None,
                   select: FrameSelection) -> tuple[Poses | None, str | None]:
    """The robot poses ``--poses`` or ``--odom-topic`` give, and what they came from.

    Parameters
    ----------
    inputs : list of str
        The command's inputs.
    poses_file : Path or None
        ``--poses``.
    odom_topic : str or None
        ``--odom-topic`` (a bag input's odometry, at the frame times: :func:`bag_poses`).
    select : FrameSelection
        The frames read.

    Returns
    -------
    poses : Poses or None
        None when neither option is given.
    source : str or None
        The file, or the bag and topic, for messages and summaries.

    Raises
    ------
    ConfigError
        When both are given, or ``--odom-topic`` without a bag.
    PoseFileError, InputImageError
        When the poses cannot be read.
    """
    from lasercal.errors import ConfigError
    from lasercal.io.poses import read_poses

    if odom_topic is not None and poses_file is not None:
        raise ConfigError("--poses and --odom-topic: give one source of poses")
    if odom_topic is not None:
        return bag_poses(inputs, odom_topic, select), f"{bag_input(inputs)} {odom_topic}"
    if poses_file is not None:
        return read_poses(poses_file), str(poses_file)
    return None, None


def check_bag_camera(stream: FrameStream, requested: str | None,
                     camera: Camera) -> dict[str, Any] | None:
    """Check a bag's camera_info against the rig's camera (``--camera-info-topic``).

    Parameters
    ----------
    stream : FrameStream
        The command's frames.
    requested : str or None
        The topic asked for; None: the one beside the image topic, if exactly one
        (:func:`lasercal.io.bag_in.choose_camera_info_topic`).
    camera : Camera
        The rig's.

    Returns
    -------
    dict or None
        ``{"topic", "agrees": True, "max_diff_px", "tolerance_px"}`` for the summary; None when
        nothing was checked (no bag, or no camera_info beside its images).

    Raises
    ------
    RigFileError
        When they disagree (one line: what and by how much).
    ConfigError
        When a topic is requested and the input is not a bag.
    InputImageError
        When the requested topic is missing or unreadable.
    """
    from lasercal.errors import ConfigError
    from lasercal.io.bag_in import (
        bag_topics,
        check_camera_info,
        choose_camera_info_topic,
        read_camera_info,
    )

    if stream.bag is None or stream.topic is None:
        if requested is not None:
            raise ConfigError(f"--camera-info-topic {requested}: the input is not a ROS bag or "
                              "MCAP file")
        return None
    topic = choose_camera_info_topic(bag_topics(stream.bag), requested, stream.topic,
                                     bag=stream.bag)
    if topic is None:
        return None
    tol = 0.5
    miss = check_camera_info(read_camera_info(stream.bag, topic), camera, tol_px=tol,
                             source=f"{stream.bag} {topic}")
    return {"topic": topic, "agrees": True, "max_diff_px": round(miss, 4), "tolerance_px": tol}
