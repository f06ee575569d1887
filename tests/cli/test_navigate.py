import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from lasercal.cli._options import SKIPPED_EXIT_CODE
from lasercal.io.pointcloud import read_points_ply
from tests._paths import CALIB_DATA
from tests.cli._faults import folder_files, kill_at, siblings

runner = CliRunner()


def make_app() -> typer.Typer:
    # the commands as lasercal runs them (main.py registers them with its error handling)
    from lasercal.cli.main import app

    return app


def _frames(tmp_path: Path, n: int, blank: bool = False) -> list[str]:
    import cv2

    from lasercal.frames import T_world_robot
    from lasercal.scene import Cylinder, Target, World
    from lasercal.sim.loop import default_sim_rig, scaled_camera
    from lasercal.sim.render import Renderer
    from lasercal.sim.render.config import DEFAULT_RENDER, LaserSpec

    rig = default_sim_rig()
    cam = scaled_camera(rig.camera, 0.5)
    world = World(cylinders=(Cylinder((1.0, 0.1), 0.25),), target=Target((3.0, -0.5)))
    r = Renderer(cam, config=DEFAULT_RENDER.fast())
    names = []
    for i in range(n):
        T = T_world_robot(0.03 * i, 0.0, 0.0) @ rig.mount.T_robot_cam
        img = r.world_view(LaserSpec(plane=rig.laser, power=60.0), world, T, rng=i).image
        if blank:
            img = np.full_like(img, 60)
        p = tmp_path / f"f{i:02d}.png"
        cv2.imwrite(str(p), img[..., ::-1])
        names.append(str(p))
    return names


@pytest.fixture
def rig_file(tmp_path):
    from dataclasses import replace

    from lasercal.io import rigfile
    from lasercal.sim.loop import default_sim_rig, scaled_camera

    rig = default_sim_rig()
    path = tmp_path / "rig.yaml"
    rigfile.save_rig(path, replace(rig, camera=scaled_camera(rig.camera, 0.5)))
    return path


def test_navigate_replays_frames(tmp_path, rig_file):
    frames = _frames(tmp_path, 4)
    out = tmp_path / "nav"
    res = runner.invoke(make_app(), ["navigate", *frames, "--calib", str(rig_file), "-o",
                                     str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["frames"] == 4
    rows = (out / "commands.csv").read_text().splitlines()
    assert rows[0].startswith("frame,name,t,decision,omega_l,omega_r") and len(rows) == 5
    # a cylinder 0.75 m ahead, mostly left of the centre line: Table 1 turns right
    assert all(",turn_right," in r for r in rows[1:])
    assert (out / "birdseye.png").stat().st_size > 0
    assert len((out / "trajectory.csv").read_text().splitlines()) == 6   # start + 4 steps


def test_navigate_without_stripe_keeps_heading_slowly(tmp_path, rig_file):
    frames = _frames(tmp_path, 3, blank=True)
    out = tmp_path / "nav"
    res = runner.invoke(make_app(), ["navigate", *frames, "--calib", str(rig_file), "-o",
                                     str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    lines = [json.loads(x) for x in (out / "decisions.jsonl").read_text().splitlines()]
    assert [d["decision"] for d in lines] == ["keep_heading"] * 3
    assert all(d["forward_scale"] < 1 and d["omega_l"] == d["omega_r"] for d in lines)


def test_navigate_errors_are_one_line(tmp_path, rig_file):
    res = runner.invoke(make_app(), ["navigate", str(tmp_path / "missing*.png"), "--calib",
                                     str(rig_file), "-o", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert len(res.stderr.strip().splitlines()) == 1


# ---- navigate and reconstruct share the frame pipeline -----------------------------------------

@pytest.mark.parametrize("flags", [[], ["--preset", "fast", "--no-crop", "--orientation",
                                        "horizontal"]])
def test_navigate_sees_what_reconstruct_sees_on_the_sequence(tmp_path, flags):
    # the same frames through both commands: the same points and obstacles, frame by frame
    # (reconstruct writes no decision and navigate no map: only the per-frame parts compare)
    rig = str(CALIB_DATA / "rig.yaml")
    seq = str(CALIB_DATA / "sequence")
    app = make_app()
    for cmd in ("reconstruct", "navigate"):
        res = runner.invoke(app, [cmd, seq, "--calib", rig, "-o", str(tmp_path / cmd), "-q",
                                  *flags])
        assert res.exit_code == 0, res.output
    rec = [json.loads(x) for x in (tmp_path / "reconstruct" / "frames.jsonl").read_text()
           .splitlines()]
    nav = [json.loads(x) for x in (tmp_path / "navigate" / "decisions.jsonl").read_text()
           .splitlines()]
    assert len(rec) == len(nav) == 30
    assert [r["file"] for r in rec] == [n["name"] for n in nav]
    assert [r["n_points"] for r in rec] == [n["n_points"] for n in nav]
    assert [r["obstacles"] for r in rec] == [n["obstacles"] for n in nav]
    assert sum(len(r["obstacles"]) for r in rec) > 30          # the sequence has obstacles
    # the points themselves: navigate's points.ply is reconstruct's, byte for byte
    ply = [(tmp_path / cmd / "points.ply").read_bytes() for cmd in ("reconstruct", "navigate")]
    assert ply[0] == ply[1]
    assert len(read_points_ply(tmp_path / "navigate" / "points.ply")) == sum(
        r["n_points"] for r in rec)


def test_navigate_subtracts_laser_off_twins(tmp_path):
    import cv2

    from lasercal.io import rigfile
    from tests.sensing.test_reconstruct import BOX, RIG, _image

    rng = np.random.default_rng(6)
    on, off = _image(BOX, rng), _image(BOX, rng, stripe=False)
    # a red poster just above the stripe, in both frames: only the off-subtraction removes it
    for img in (on, off):
        img[280:290, 200:400, 0] = 250
    d = tmp_path / "in"
    d.mkdir()
    cv2.imwrite(str(d / "s1_on.png"), on[:, :, ::-1])
    cv2.imwrite(str(d / "s1_off.png"), off[:, :, ::-1])
    rigfile.save_rig(tmp_path / "rig.yaml", RIG)
    base = ["navigate", "--calib", str(tmp_path / "rig.yaml"), "--json"]
    res = runner.invoke(make_app(), [*base, str(d), "-o", str(tmp_path / "twin"), "--twin-on",
                                     "_on", "--twin-off", "_off"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["frames"] == 1               # the off frame is no frame
    twin = json.loads((tmp_path / "twin" / "decisions.jsonl").read_text())
    assert twin["name"].endswith("s1_on.png") and twin["n_points"] == 640
    assert len(twin["obstacles"]) == 1
    assert twin["obstacles"][0]["near_m"] == pytest.approx(1.0, abs=5e-3)
    # the laser-on frame alone: the poster hides the stripe in its 200 columns (ambiguous peaks)
    res = runner.invoke(make_app(), [*base, str(d / "s1_on.png"), "-o", str(tmp_path / "on")])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "on" / "decisions.jsonl").read_text())["n_points"] == 440


@pytest.mark.parametrize(("flags", "message"), [
    (["--twin-off", "_off"], "--twin-on and --twin-off: give both"),
    (["--orientation", "diagonal"], "orientation: expected one of auto, horizontal, vertical"),
    (["--preset", "turbo"], "preset: expected one of default, fast, paper, steger"),
])
def test_navigate_bad_option_is_one_line_error(tmp_path, rig_file, flags, message):
    frames = _frames(tmp_path, 1)
    res = runner.invoke(make_app(), ["navigate", *frames, "--calib", str(rig_file), "-o",
                                     str(tmp_path / "o"), *flags])
    assert res.exit_code == 2
    assert message in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_shared_options_are_one_definition():
    from typer.main import get_command

    group = get_command(make_app())
    ctx = group.make_context("lasercal", ["navigate", "--help"], resilient_parsing=True)
    cmds = {name: group.get_command(ctx, name) for name in ("navigate", "reconstruct")}
    shared = ("preset", "orientation", "crop", "twin_on", "twin_off", "force", "strict",
              "quiet", "json_out")
    params = {name: {p.name: p for p in cmd.params} for name, cmd in cmds.items()}
    for name in shared:
        nav, rec = params["navigate"][name], params["reconstruct"][name]
        assert (nav.opts, nav.secondary_opts, nav.help, nav.default) == (
            rec.opts, rec.secondary_opts, rec.help, rec.default), name
    # flags show no value placeholder in --help
    for name in ("navigate", "reconstruct"):
        res = runner.invoke(make_app(), [name, "--help"], env={"COLUMNS": "200"})
        assert res.exit_code == 0
        lines = [ln for ln in res.stdout.splitlines() if any(
            f in ln for f in ("--crop", "--quiet", "--json", "--help "))]
        assert len(lines) == 4 and not any("<bool>" in ln for ln in lines)
        assert "--orientation" in res.stdout and "--twin-on" in res.stdout


# ---- the output folder is one unit; exit codes ----

@pytest.mark.parametrize(("point", "call"), [
    ("lasercal.nav.replay.ReplayWriter.add_frame", 1),    # mid-run
    ("lasercal.io.pointcloud.PointsPlyWriter.close", 1),  # after the csv, jsonl and ply files
    ("lasercal.nav.replay.ReplayWriter.close", 1),        # all four in place
    ("lasercal.plots.nav.plot_path", 1),              # during the plot
    ("manifest", 1), ("swap", 1),
])
def test_navigate_interrupted_run_leaves_the_earlier_run(tmp_path, rig_file, monkeypatch,
                                                         point, call):
    frames = _frames(tmp_path, 2)
    out = tmp_path / "nav"
    args = ["navigate", "--calib", str(rig_file), "-o", str(out), "-q"]
    assert runner.invoke(make_app(), [*args, *frames]).exit_code == 0
    before = folder_files(out)
    kill = kill_at(monkeypatch, point, call=call)
    res = runner.invoke(make_app(), [*args, frames[0]])     # a different run: one frame
    assert res.exit_code == 130 and res.stderr.strip() == "error: interrupted"
    assert (kill.new is None) == (point not in ("manifest", "swap"))
    assert folder_files(out) == before and siblings(out) == []


def test_navigate_all_frames_unreadable_exits_2_and_keeps_the_earlier_folder(tmp_path,
                                                                             rig_file):
    out = tmp_path / "nav"
    args = ["navigate", "--calib", str(rig_file), "-o", str(out)]
    assert runner.invoke(make_app(), [*args, *_frames(tmp_path, 1), "-q"]).exit_code == 0
    before = folder_files(out)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "f00.png").write_bytes(b"not a png")
    res = runner.invoke(make_app(), [*args, str(bad)])
    assert res.exit_code == 2
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "no usable frame: all 1 input frame(s) were unreadable" in errors[0]
    assert folder_files(out) == before


def test_navigate_counts_skipped_frames_and_strict_exits_3(tmp_path, rig_file):
    _frames(tmp_path, 1)
    (tmp_path / "f01.png").write_bytes(b"not a png")
    args = ["navigate", str(tmp_path / "f*.png"), "--calib", str(rig_file), "-o",
            str(tmp_path / "nav")]
    res = runner.invoke(make_app(), [*args, "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["frames"] == 1 and summary["n_skipped"] == 1
    assert summary["skipped"][0][0].endswith("f01.png")
    res = runner.invoke(make_app(), args)
    assert res.exit_code == 0 and "(1 skipped, unreadable)" in res.stdout
    res = runner.invoke(make_app(), [*args, "--strict", "-q"])
    assert res.exit_code == SKIPPED_EXIT_CODE
    assert "--strict: 1 of 2 input frame(s) skipped" in res.stderr
    assert (tmp_path / "nav" / "decisions.jsonl").read_text().count("\n") == 1


def test_navigate_refuses_frames_of_another_size_than_the_rig(tmp_path):
    from lasercal.io import rigfile
    from lasercal.sim.loop import default_sim_rig

    full = tmp_path / "full.yaml"
    rigfile.save_rig(full, default_sim_rig())  # 640x480; the frames are 320x240
    frames = _frames(tmp_path, 2)
    out = tmp_path / "nav"
    res = runner.invoke(make_app(), ["navigate", *frames, "--calib", str(full), "-o", str(out)])
    assert res.exit_code == 2
    line, = res.stderr.strip().splitlines()
    assert "f00.png: image is 320x240 but the rig's camera is 640x480" in line
    assert not out.exists()


def test_navigate_and_reconstruct_name_the_laser_colour_they_used(tmp_path, rig_file):
    frames = _frames(tmp_path, 2)
    for command in ("navigate", "reconstruct"):
        res = runner.invoke(make_app(), [command, *frames, "--calib", str(rig_file), "-o",
                                         str(tmp_path / command), "--json"])
        assert res.exit_code == 0, res.output
        color = json.loads(res.stdout)["laser_color"]
        assert (color["color"], color["source"]) == ("red", "chroma")
        res = runner.invoke(make_app(), [command, *frames, "--calib", str(rig_file), "-o",
                                         str(tmp_path / command), "--json", "--color", "blue"])
        assert json.loads(res.stdout)["laser_color"] == {"color": "blue", "source": "option"}


def test_a_video_is_dead_reckoned_at_its_own_frame_rate(tmp_path):
    import cv2

    seq = CALIB_DATA / "sequence"
    pngs = sorted(seq.glob("frame_*.png"))[:12]
    frames = [cv2.imread(str(p)) for p in pngs]
    video = tmp_path / "run.avi"       # lossless FFV1: the frames as the PNGs have them
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"FFV1"), 10.0,
                             frames[0].shape[1::-1])
    for f in frames:
        writer.write(f)
    writer.release()
    rig = str(CALIB_DATA / "rig.yaml")

    def run(*args):
        res = runner.invoke(make_app(), ["navigate", *args, "--calib", rig, "-o",
                                         str(tmp_path / f"n{len(list(tmp_path.iterdir()))}"),
                                         "--json"])
        assert res.exit_code == 0, res.output
        return json.loads(res.stdout)

    own = run(str(video))
    assert own["frame_rate"] == {"hz": 10.0, "from": str(video)}
    png = run(*map(str, pngs), "--fps", "10")
    assert png["frame_rate"] == {"hz": 10.0, "from": "--fps"}
    np.testing.assert_allclose(own["final_pose"], png["final_pose"], atol=1e-4)
    given = run(str(video), "--fps", "30")   # --fps wins: a third of the path
    assert given["frame_rate"]["from"] == "--fps"
    assert np.hypot(*np.subtract(own["final_pose"], given["final_pose"])[:2]) > 0.05
    res = runner.invoke(make_app(), ["navigate", str(video), "--calib", rig, "-o",
                                     str(tmp_path / "human")])
    assert "dead-reckoned at 10 frames/s, the rate of" in " ".join(res.stdout.split())
