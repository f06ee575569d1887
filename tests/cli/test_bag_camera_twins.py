"""A bag's camera_info checked against the rig; laser-off twins from a topic or alternate frames."""

import json
from dataclasses import replace

import numpy as np
import pytest
from typer.testing import CliRunner

from lasercal.cli.main import app
from lasercal.io import rigfile
from tests.cli.test_bags import _bag
from tests.cli.test_navigate import rig_file  # noqa: F401 - the fixture is used
from tests.io.test_bag_in import (
    camera_info_msg,
    image_msg,
    odometry_msg,
    typestore,
    write_bag,
)
from tests.sensing.test_reconstruct import BOX, RIG, _image

runner = CliRunner()
T0_NS = 1_700_000_000 * 10**9
PERIOD_NS = 50_000_000          # 20 Hz


def _info_bag(tmp_path, camera, topic="/cam/camera_info"):
    """test_bags' rendered frames on /cam/image, with a camera_info of ``camera``."""
    ts = typestore("mcap")
    bag, _ = _bag(tmp_path, "mcap", n=2, odometry=False)
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        msgs = [(c.topic, reader.deserialize(raw, c.msgtype), t)
                for c, t, raw in reader.messages()]
    msgs.append((topic, camera_info_msg(ts, camera, 10**9), 10**9))
    return write_bag(tmp_path / "with_info", "mcap", sorted(msgs, key=lambda m: m[2]))


def test_a_camera_info_that_agrees_is_noted(tmp_path, rig_file):  # noqa: F811
    camera = rigfile.load_rig(rig_file).camera
    bag = _info_bag(tmp_path, camera)
    for command in ("reconstruct", "navigate"):
        res = runner.invoke(app, [command, str(bag), "--calib", str(rig_file), "-o",
                                  str(tmp_path / command), "--json"])
        assert res.exit_code == 0, res.output
        info = json.loads(res.stdout)["camera_info"]
        assert info["topic"] == "/cam/camera_info" and info["agrees"] is True
        assert info["max_diff_px"] < 1e-6
    res = runner.invoke(app, ["reconstruct", str(bag), "--calib", str(rig_file), "-o",
                              str(tmp_path / "t")])
    assert "camera_info /cam/camera_info" in res.stdout and "agrees" in res.stdout


def test_a_camera_info_that_disagrees_is_a_one_line_error(tmp_path, rig_file):  # noqa: F811
    camera = rigfile.load_rig(rig_file).camera
    K = camera.K.copy()
    K[0, 0] *= 1.05
    bag = _info_bag(tmp_path, replace(camera, K=K))
    out = tmp_path / "nav"
    for command in ("reconstruct", "navigate"):
        res = runner.invoke(app, [command, str(bag), "--calib", str(rig_file), "-o", str(out)])
        assert res.exit_code == 2
        line, = res.stderr.strip().splitlines()
        assert "/cam/camera_info: the camera model differs from the rig's by up to" in line
        assert not out.exists()
    # asked for by name: a missing topic, or camera_info for file inputs
    res = runner.invoke(app, ["navigate", str(bag), "--calib", str(rig_file), "-o", str(out),
                              "--camera-info-topic", "/left/camera_info"])
    assert res.exit_code == 2 and "no such topic" in res.stderr
    res = runner.invoke(app, ["navigate", str(tmp_path / "f00.png"), "--calib", str(rig_file),
                              "-o", str(out), "--camera-info-topic", "/cam/camera_info"])
    assert res.exit_code == 2 and "not a ROS bag" in res.stderr


def test_camera_info_elsewhere_is_not_guessed(tmp_path, rig_file):  # noqa: F811
    camera = rigfile.load_rig(rig_file).camera
    K = camera.K.copy()
    K[0, 0] *= 1.05
    bag = _info_bag(tmp_path, replace(camera, K=K), topic="/other/camera_info")
    res = runner.invoke(app, ["navigate", str(bag), "--calib", str(rig_file), "-o",
                              str(tmp_path / "n"), "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["camera_info"] is None


# ---- laser-off twins ---------------------------------------------------------------------------

def _scenes(n, seed=6):
    """Laser-on and laser-off frames of a box, with a red poster above the stripe in both."""
    rng = np.random.default_rng(seed)
    on, off = [], []
    for _ in range(n):
        a, b = _image(BOX, rng), _image(BOX, rng, stripe=False)
        for img in (a, b):
            img[280:290, 200:400, 0] = 250
        on.append(a)
        off.append(b)
    return on, off


@pytest.fixture
def rig640(tmp_path):
    path = tmp_path / "rig640.yaml"
    rigfile.save_rig(path, RIG)
    return path


def _n_points(out, command):
    name = "frames.jsonl" if command == "reconstruct" else "decisions.jsonl"
    return [json.loads(x)["n_points"] for x in (out / name).read_text().splitlines()]


@pytest.mark.parametrize("command", ["reconstruct", "navigate"])
def test_twins_from_a_second_topic_are_paired_by_stamp(tmp_path, rig640, command):
    ts = typestore("mcap")
    on, off = _scenes(4)
    msgs = []
    for i in range(4):
        t = T0_NS + i * PERIOD_NS
        msgs.append(("/cam/image", image_msg(ts, on[i], "rgb8", t), t))
        if i != 2:                       # frame 2's twin was lost; the others are 10 ms late
            msgs.append(("/cam/off", image_msg(ts, off[i], "rgb8", t + 10**7), t + 10**7))
    bag = write_bag(tmp_path / "b", "mcap", sorted(msgs, key=lambda m: m[2]))
    out = tmp_path / "out"
    res = runner.invoke(app, [command, str(bag), "--calib", str(rig640), "-o", str(out),
                              "--topic", "/cam/image", "--twin-topic", "/cam/off", "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["twins"]["pairs"] == 3
    assert summary["twins"]["convention"] == "topic /cam/off (nearest stamp within 0.025 s)"
    # the twin removes the poster: every column has its stripe point; without it 200 are lost
    assert _n_points(out, command) == [640, 640, 440, 640]
    warned = summary["warnings"]
    assert len(warned) == 1 and "1 frame(s) have no laser-off twin on" in warned[0]
    assert f"{bag}#000002" in warned[0]


@pytest.mark.parametrize("off_first", [False, True])
def test_alternate_frames_pair_whichever_comes_first(tmp_path, rig640, off_first):
    ts = typestore("ros1")
    on, off = _scenes(3)
    seq = [img for pair in zip(on, off, strict=True) for img in (pair[::-1] if off_first
                                                                 else pair)]
    msgs = [("/cam", image_msg(ts, img, "bgr8", T0_NS + i * PERIOD_NS), T0_NS + i * PERIOD_NS)
            for i, img in enumerate(seq)]
    # odometry driving 1 m/s along x from T0
    msgs += [("/odom", odometry_msg(ts, T0_NS + k * 10**7, k * 0.01, 0.0, 0.0), T0_NS + k * 10**7)
             for k in range(40)]
    bag = write_bag(tmp_path / "b", "ros1", sorted(msgs, key=lambda m: m[2]))
    out = tmp_path / "nav"
    res = runner.invoke(app, ["navigate", str(bag), "--calib", str(rig640), "-o", str(out),
                              "--twin", "alternate", "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["frames"] == 3 and summary["twins"]["pairs"] == 3
    assert _n_points(out, "navigate") == [640, 640, 640]
    names = [json.loads(x)["name"] for x in (out / "decisions.jsonl").read_text().splitlines()]
    first = 1 if off_first else 0        # each pair is named as its laser-on frame
    assert names == [f"{bag}#{2 * i + first:06d}" for i in range(3)]
    # --start/--stop count pairs
    res = runner.invoke(app, ["reconstruct", str(bag), "--calib", str(rig640), "-o",
                              str(tmp_path / "r"), "--twin", "alternate", "--start", "1",
                              "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["frames"] == 2
    # with the odometry: each pair's pose is the one at its laser-on frame's time
    res = runner.invoke(app, ["reconstruct", str(bag), "--calib", str(rig640), "-o",
                              str(tmp_path / "r"), "--twin", "alternate", "--odom-topic",
                              "/odom", "--json"])
    assert res.exit_code == 0, res.output
    poses = [json.loads(x)["pose"] for x in (tmp_path / "r" / "frames.jsonl").read_text()
             .splitlines()]
    want = [(2 * i + first) * PERIOD_NS * 1e-9 for i in range(3)]
    np.testing.assert_allclose([p[0] for p in poses], want, atol=1e-6)


def test_bag_twin_options_are_checked(tmp_path, rig640):
    on, _ = _scenes(1)
    ts = typestore("mcap")
    bag = write_bag(tmp_path / "b", "mcap", [("/cam", image_msg(ts, on[0], "rgb8", T0_NS),
                                              T0_NS)])
    for extra, message in ((["--twin", "sideways"], "--twin sideways: expected alternate"),
                           (["--twin-topic", "/cam"], "it is the image topic itself"),
                           (["--twin-topic", "/none"], "no topic /none"),
                           (["--twin", "alternate", "--twin-topic", "/x"], "one source of twins")):
        res = runner.invoke(app, ["navigate", str(bag), "--calib", str(rig640), "-o",
                                  str(tmp_path / "n"), *extra])
        assert res.exit_code == 2, (extra, res.output)
        line, = res.stderr.strip().splitlines()
        assert message in line
