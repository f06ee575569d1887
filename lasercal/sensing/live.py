"""Frames as they arrive from a camera: the latest frame wins when processing falls behind.

A live source reads ``cv2.VideoCapture`` on its own thread into a one-frame slot; the command
takes whatever frame is newest when it is ready for the next one, so a slow pipeline sees fresh
frames instead of a growing backlog, and :attr:`LiveFrames.dropped` counts the frames it never
saw. ``VideoCapture.read`` releases the GIL, so the reader costs the pipeline little.

A camera cannot be attached to a test machine: :func:`open_live` also takes a video file and
then plays it at its own frame rate (``realtime=True``), which is what a camera does, so the
same code path (thread, slot, drops, stop) is exercised on recorded frames.

Ctrl-C during a live run should end the run, not lose it: inside
:meth:`LiveFrames.stop_on_interrupt` the first SIGINT stops the source after the frame being
processed, so the command finishes and writes its outputs whole; a second one interrupts at once.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

from lasercal.errors import InputImageError
from lasercal.sensing.image_header import ImageLimits
from lasercal.sensing.reconstruct import FrameInput

__all__ = ["LiveFrames", "open_live"]


@dataclass
class _Slot:
    """The newest frame and its sequence number, guarded by the source's condition."""

    image: NDArray[np.uint8] | None = None
    seq: int = -1
    time_s: float = float("nan")
    done: bool = False
    error: str | None = None


class LiveFrames:
    """An iterator of :class:`FrameInput` from a running capture; close it (or exhaust it).

    Parameters
    ----------
    capture : cv2.VideoCapture
        Opened.
    name : str
        What to call the source in frame names (``camera0#000012``).
    fps : float or None
        Pace of a recorded source (a video file played as a camera would deliver it); None:
        as fast as the capture delivers (a real camera paces itself).
    limits : ImageLimits
        Largest frame accepted (checked on the first frame).

    Attributes
    ----------
    delivered : int
        Frames handed to the consumer.
    dropped : int
        Frames the capture produced that the consumer never took (it was busy).
    last_time_s : float
        When the frame handed out last was read from the capture, seconds since the epoch
        (``time.time()``); NaN before the first.
    interrupted : bool
        Whether a Ctrl-C (inside :meth:`stop_on_interrupt`) ended the source.
    """

    def __init__(self, capture: cv2.VideoCapture, *, name: str, fps: float | None,
                 limits: ImageLimits) -> None:
        self.name, self.delivered, self.dropped = name, 0, 0
        self.last_time_s, self.interrupted = float("nan"), False
        self._cap, self._fps, self._limits = capture, fps, limits
        self._slot, self._cond = _Slot(), threading.Condition()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._read, name=f"lasercal-{name}", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        t0, n = time.perf_counter(), 0
        while not self._stop.is_set():
            ok, bgr = self._cap.read()
            if not ok:
                break
            if self._fps:  # a recording: deliver frame n at n / fps, as a camera would
                time.sleep(max(0.0, t0 + n / self._fps - time.perf_counter()))
            rgb = cast("NDArray[np.uint8]", cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
            with self._cond:
                self._slot.image, self._slot.seq, self._slot.time_s = rgb, n, time.time()
                self._cond.notify()
            n += 1
        with self._cond:
            self._slot.done = True
            self._cond.notify()

    def __iter__(self) -> Iterator[FrameInput]:
        last = -1
        try:
            while True:
                with self._cond:
                    # a timeout, so that a stop (Ctrl-C) is seen without waiting for a frame
                    while not (self._slot.seq > last or self._slot.done or self._stop.is_set()):
                        self._cond.wait(0.1)
                    if self._stop.is_set() or self._slot.seq <= last:  # stopped, or done
                        return
                    image, seq, self.last_time_s = (self._slot.image, self._slot.seq,
                                                    self._slot.time_s)
                assert image is not None
                self._check_size(image)
                self.dropped += seq - last - 1
                last = seq
                self.delivered += 1
                yield FrameInput(f"{self.name}#{seq:06d}", image, time_s=self.last_time_s)
        finally:
            self.close()

    def _check_size(self, image: NDArray[np.uint8]) -> None:
        h, w = image.shape[:2]
        if self.delivered == 0 and (w * h > self._limits.max_pixels
                                    or max(w, h) > self._limits.max_side_px):
            raise InputImageError(f"{self.name}: frames are {w}x{h}, over the image limits")

    def stop(self) -> None:
        """End the iteration before the next frame (safe from a signal handler)."""
        self._stop.set()

    @contextmanager
    def stop_on_interrupt(self) -> Iterator[LiveFrames]:
        """Within the block, the first Ctrl-C ends the source instead of the program.

        The frame being processed is finished and the iteration then ends, so the caller
        writes its outputs as after the last frame; :attr:`interrupted` says it happened. The
        handler gives way to the previous one at once, so a second Ctrl-C interrupts as usual.
        Outside the main thread (where Python delivers signals) this does nothing.

        Yields
        ------
        LiveFrames
            This source.
        """
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = signal.getsignal(signal.SIGINT)
        if previous is None:  # a handler installed outside Python: give way to the default
            previous = signal.SIG_DFL

        def interrupt(signum: int, frame: FrameType | None) -> None:
            self.interrupted = True
            self.stop()
            signal.signal(signal.SIGINT, previous)

        signal.signal(signal.SIGINT, interrupt)
        try:
            yield self
        finally:
            signal.signal(signal.SIGINT, previous)

    def close(self) -> None:
        """Stop reading and release the capture (idempotent)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)
        self._cap.release()


def open_live(source: str | int, *, realtime: bool = True,
              limits: ImageLimits | None = None) -> LiveFrames:
    """Open a camera (``0``, ``"/dev/video2"``) or a video played as one.

    Parameters
    ----------
    source : int or str
        A camera index, a device path, or a video file.
    realtime : bool
        A video file is played at its frame rate (what a camera does); False reads it as fast
        as it decodes (then nothing is dropped unless the pipeline is slower than decoding).
    limits : ImageLimits, optional
        Largest frame accepted.

    Returns
    -------
    LiveFrames

    Raises
    ------
    InputImageError
        When the source cannot be opened (naming it).
    """
    limits = ImageLimits() if limits is None else limits
    index = int(source) if isinstance(source, int) or str(source).isdigit() else None
    text = str(source)
    cap = _open_capture(index if index is not None else text)
    if not cap.isOpened():
        cap.release()
        what = f"camera {index}" if index is not None else text
        raise InputImageError(f"{what}: cannot open it as a camera or video (no such device, "
                              "or no permission to read it)")
    is_file = index is None and Path(text).is_file()
    fps = cap.get(cv2.CAP_PROP_FPS) if is_file and realtime else None
    name = f"camera{index}" if index is not None else (Path(text).name if is_file else text)
    return LiveFrames(cap, name=name, fps=fps if fps and fps > 0 else None, limits=limits)


def _open_capture(source: int | str) -> cv2.VideoCapture:
    """``cv2.VideoCapture(source)`` without OpenCV's own warnings on a failure (reported here)."""
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    try:
        return cv2.VideoCapture(source)
    finally:
        cv2.utils.logging.setLogLevel(level)
