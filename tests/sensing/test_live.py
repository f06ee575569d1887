"""A live source, tested with a video file played at its frame rate (no camera here)."""

import signal
import time

import cv2
import numpy as np
import pytest

from lasercal.errors import InputImageError
from lasercal.sensing.live import open_live


# Python's own Ctrl-C handler for each test (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("python_sigint")


def _video(path, n=20, fps=50.0, size=(64, 48)):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    for i in range(n):
        frame = np.full((size[1], size[0], 3), 0, np.uint8)
        frame[:, :, 2] = 8 * i  # red rises frame by frame: which frame arrived is visible
        writer.write(frame)
    writer.release()
    return path


def test_frames_come_in_order_each_once_the_last_always_and_the_rest_counted(tmp_path):
    # read as fast as the file decodes: a consumer that falls behind on a loaded machine
    # misses frames (the latest wins), so which ones cannot be asserted, only that none is
    # repeated or reordered, the last is delivered, and every frame is accounted for
    live = open_live(str(_video(tmp_path / "v.avi")), realtime=False)
    frames = list(live)
    seq = [int(f.name.rsplit("#", 1)[1]) for f in frames]
    assert seq == sorted(set(seq)) and seq[-1] == 19
    assert live.delivered == len(frames) and live.delivered + live.dropped == 20
    red = [int(f.image[..., 0].mean()) for f in frames]
    assert red == sorted(red) and frames[0].image.shape == (48, 64, 3)


def test_a_slow_consumer_gets_the_latest_frame_and_the_drops_are_counted(tmp_path):
    live = open_live(str(_video(tmp_path / "v.avi", n=30, fps=50.0)))  # played at 50 Hz
    seen = []
    for f in live:
        seen.append(int(f.name.rsplit("#", 1)[1]))
        time.sleep(0.1)  # 5 frame periods per frame: about four of five frames are missed
    assert live.delivered == len(seen) and live.delivered + live.dropped == 30
    assert live.dropped >= 10 and seen == sorted(seen) and len(set(seen)) == len(seen)


def test_stopping_early_releases_the_source(tmp_path):
    live = open_live(str(_video(tmp_path / "v.avi")))
    for _ in live:
        break  # as Ctrl-C would: the generator closes, the reader thread stops
    assert not live._thread.is_alive()


def test_a_missing_device_is_one_line(tmp_path):
    with pytest.raises(InputImageError, match="cannot open it as a camera"):
        open_live(str(tmp_path / "nope.avi"))


def test_a_url_that_cannot_be_opened_is_named_as_given():
    with pytest.raises(InputImageError, match=r"^http://127\.0\.0\.1:9/cam\.mjpg: cannot open"):
        open_live("http://127.0.0.1:9/cam.mjpg")


def test_ctrl_c_inside_stop_on_interrupt_ends_the_frames_after_the_current_one(tmp_path):

    live = open_live(str(_video(tmp_path / "v.avi")), realtime=False)
    seen = []
    with live.stop_on_interrupt():
        for f in live:
            seen.append(f)
            if len(seen) == 2:
                signal.raise_signal(signal.SIGINT)   # the handler stops the source, no raise
                seen.append("still running")
    assert len(seen) == 3 and live.interrupted and not live._thread.is_alive()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert [f.name for f in seen[:2]] == ["v.avi#000000", "v.avi#000001"]
    assert np.isfinite(live.last_time_s)


def test_a_second_ctrl_c_interrupts_at_once(tmp_path):

    live = open_live(str(_video(tmp_path / "v.avi")), realtime=False)
    with pytest.raises(KeyboardInterrupt), live.stop_on_interrupt():
        for _ in live:
            signal.raise_signal(signal.SIGINT)
            signal.raise_signal(signal.SIGINT)
    assert live.interrupted and not live._thread.is_alive()
