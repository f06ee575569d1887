"""--device: frames as a camera delivers them (a video played at its rate), Ctrl-C ends the run."""

import json
import signal

import cv2
import pytest
from typer.testing import CliRunner

from lasercal.cli.main import app
from lasercal.io.outdir import MANIFEST_NAME
from lasercal.io.pointcloud import read_points_ply
from tests.cli.test_navigate import _frames, rig_file  # noqa: F401 - the fixture is used


# Python's own Ctrl-C handler for each test (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("python_sigint")


runner = CliRunner()


def _video(tmp_path, n=8, fps=20.0):
    """The rendered frames as an MJPEG video (a camera's usual format)."""
    frames = [cv2.imread(p) for p in _frames(tmp_path, n)]
    h, w = frames[0].shape[:2]
    path = tmp_path / "cam.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    for f in frames:
        writer.write(f)
    writer.release()
    return path


def _interrupt_after(monkeypatch, n):
    """Ctrl-C (a real SIGINT) while the n-th frame is being processed."""
    from lasercal.sensing.pipeline import FramePipeline

    call = FramePipeline.__call__
    count = [0]

    def process(self, *args, **kwargs):
        count[0] += 1
        if count[0] == n:
            signal.raise_signal(signal.SIGINT)
        return call(self, *args, **kwargs)

    monkeypatch.setattr(FramePipeline, "__call__", process)


def test_reconstruct_from_a_device_counts_what_it_processed_and_dropped(tmp_path, rig_file):  # noqa: F811
    video = _video(tmp_path)
    out = tmp_path / "rec"
    res = runner.invoke(app, ["reconstruct", "--device", str(video), "--calib", str(rig_file),
                              "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    live = summary["live"]
    assert live["source"] == "cam.avi" and live["interrupted"] is False
    assert live["frames_delivered"] + live["frames_dropped"] == 8
    assert summary["frames"] == live["frames_delivered"] >= 1 and summary["points"] > 0
    names = [json.loads(x)["file"] for x in (out / "frames.jsonl").read_text().splitlines()]
    assert names == sorted(names) and names[0].startswith("cam.avi#")


@pytest.mark.parametrize("command", ["reconstruct", "navigate"])
def test_ctrl_c_ends_a_live_run_with_its_outputs_whole(tmp_path, rig_file, monkeypatch,  # noqa: F811
                                                      command):
    video = _video(tmp_path, n=12, fps=10.0)   # 1.2 s of video: the run is cut short
    _interrupt_after(monkeypatch, 3)
    out = tmp_path / "run"
    res = runner.invoke(app, [command, "--device", str(video), "--calib", str(rig_file), "-o",
                              str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["live"]["interrupted"] is True and summary["live"]["frames_delivered"] == 3
    assert summary["frames"] == 3
    assert (out / MANIFEST_NAME).is_file()                        # the folder is complete
    per_frame = out / ("frames.jsonl" if command == "reconstruct" else "decisions.jsonl")
    assert len(per_frame.read_text().splitlines()) == 3
    assert {int(f) for f in read_points_ply(out / "points.ply")["frame"]} <= {0, 1, 2}
    # the SIGINT handler is the default one again
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_navigate_from_a_device_dead_reckons_over_the_frames_it_dropped(
        tmp_path, rig_file, monkeypatch):  # noqa: F811
    import time

    from lasercal.sensing.pipeline import FramePipeline

    video = _video(tmp_path, n=12, fps=10.0)
    call = FramePipeline.__call__

    def slow(self, *args, **kwargs):     # a pipeline slower than the camera: frames are dropped
        time.sleep(0.25)
        return call(self, *args, **kwargs)

    monkeypatch.setattr(FramePipeline, "__call__", slow)
    out = tmp_path / "nav"
    res = runner.invoke(app, ["navigate", "--device", str(video), "--calib", str(rig_file),
                              "--fps", "10", "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["live"]["frames_dropped"] > 0
    rows = [line.split(",") for line in (out / "commands.csv").read_text().splitlines()[1:]]
    seq = [int(r[1].strip('"').split("#")[1]) for r in rows]
    t = [float(r[2]) for r in rows]
    assert seq[-1] - seq[0] > len(seq) - 1           # frames were skipped between those kept
    # the frames' times are their capture times, 0.1 s a frame of the camera's: the commands
    # hold over the dropped frames too
    assert t[-1] == pytest.approx((seq[-1] - seq[0]) / 10.0, abs=0.15)


@pytest.mark.parametrize("device", ["/dev/video97", "97"])
def test_a_device_that_cannot_be_opened_is_one_line(tmp_path, rig_file, device):  # noqa: F811
    res = runner.invoke(app, ["navigate", "--device", device, "--calib", str(rig_file), "-o",
                              str(tmp_path / "n")])
    assert res.exit_code == 2
    line, = res.stderr.strip().splitlines()
    name = "camera 97" if device == "97" else device
    assert f"{name}: cannot open it as a camera" in line
    assert not (tmp_path / "n").exists()


def test_device_and_inputs_or_selection_are_refused(tmp_path, rig_file):  # noqa: F811
    video = _video(tmp_path, n=2)
    for extra, message in (([str(video)], "give the input frames or --device, not both"),
                           (["--start", "2"], "apply to recorded inputs")):
        res = runner.invoke(app, ["reconstruct", *extra, "--calib", str(rig_file), "-o",
                                  str(tmp_path / "r"), "--device", str(video)])
        assert res.exit_code == 2, res.output
        line, = res.stderr.strip().splitlines()
        assert message in line
    # neither inputs nor a device: a usage error (one line from the lasercal program itself,
    # tests/cli/test_main.py; typer's box under CliRunner)
    res = runner.invoke(app, ["reconstruct", "--calib", str(rig_file), "-o", str(tmp_path / "r")])
    assert res.exit_code == 2 and "Missing argument 'INPUTS...'" in res.stderr
    assert not (tmp_path / "r").exists()
