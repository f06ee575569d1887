import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from typer.testing import CliRunner

from lasercal.camera import Camera
from lasercal.errors import LasercalWarning
from lasercal.frames import Mount
from lasercal.io import rigfile
from lasercal.io.poses import Poses, write_poses
from lasercal.laser_plane import LaserPlane
from lasercal.rig import Rig
from lasercal.sensing.reconstruct import FrameInput, reconstruct, write_reconstruction
from tests._paths import SHARED

F, TILT, D, H = 600.0, np.deg2rad(5.0), 0.06, 0.25
RIG = Rig(camera=Camera.ideal(640, 480, F), laser=LaserPlane.from_tilt_baseline(TILT, D),
          mount=Mount(height_m=H))
BOX = (1.0, -0.15, 0.15)   # a box front at x = 1 m spanning robot y -0.15..0.15


def _stripe_rows(box):
    """Row of the stripe in each column of a level rig: on the box front, else on the floor."""
    xt = (np.arange(640) - 319.5) / F
    z = np.full(640, (H - D) / np.tan(TILT))
    if box is not None:
        x0, y_r, y_l = box
        on = (-xt * x0 >= y_r) & (-xt * x0 <= y_l)
        z[on] = x0
    return 239.5 + F * (D + z * np.tan(TILT)) / z


def _image(box, rng, *, stripe=True):
    """A grey scene with a red Gaussian stripe (1.2 px sigma) and sensor noise."""
    v = np.arange(480.0)[:, None]
    red = np.full((480, 640), 50.0)
    if stripe:
        red += 170.0 * np.exp(-0.5 * ((v - _stripe_rows(box)[None, :]) / 1.2) ** 2)
    img = np.stack([red, np.full_like(red, 50.0), np.full_like(red, 50.0)], axis=2)
    img += rng.normal(0, 1.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def _frames(n, rng):
    return [FrameInput(f"f{i}.png", _image(BOX, rng)) for i in range(n)]


def _check_outputs(out):
    tool = SHARED / "tools" / "check_outputs.py"
    if not tool.exists():
        pytest.skip("../shared/tools/check_outputs.py absent")
    res = subprocess.run([sys.executable, str(tool), "reconstruct", str(out)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr


def test_library_pipeline_finds_the_box_and_writes_outputs(tmp_path):
    rng = np.random.default_rng(0)
    poses = Poses(frame=np.arange(3), t=np.arange(3) * 0.1, x=np.array([0.0, 0.1, 0.2]),
                  y=np.zeros(3), theta=np.zeros(3))
    rec = reconstruct(_frames(3, rng), RIG, poses=poses)
    assert rec.n_skipped == 0 and len(rec.frames) == 3
    for fr in rec.frames:
        assert len(fr.obstacles) == 1
        o = fr.obstacles[0]
        # 1 px noise-free-ish stripe (1 DN noise): centre error << 0.1 px -> depth 1 m within
        # z^2 0.1 / (f d) = 3 mm; lateral edges quantised to one column (1.7 mm at 1 m)
        assert o.near_m == pytest.approx(1.0, abs=5e-3)
        assert o.left_m == pytest.approx(0.15, abs=5e-3)
        assert o.right_m == pytest.approx(-0.15, abs=5e-3)
        assert fr.n_points > 600                     # the stripe spans the image
    # the box front seen from three poses lands at world x = 1.0 + pose x
    box_pts = rec.map_points[rec.map_points[:, 2] > 0.02]
    assert len(box_pts) > 0
    assert np.all((box_pts[:, 0] > 0.98) & (box_pts[:, 0] < 1.23))
    files = write_reconstruction(tmp_path, rec)
    assert {f.name for f in files} >= {"points.ply", "frames.jsonl", "map.ply", "map.pcd",
                                       "occupancy.png", "occupancy.yaml", "birdseye.png"}
    lines = (tmp_path / "frames.jsonl").read_text().splitlines()
    assert len(lines) == 3 and len(json.loads(lines[0])["obstacles"]) == 1
    _check_outputs(tmp_path)


def test_frame_without_stripe_is_empty_not_an_error():
    rng = np.random.default_rng(1)
    rec = reconstruct([FrameInput("dark.png", _image(None, rng, stripe=False))], RIG)
    assert rec.frames[0].n_points < 5                 # noise only: (almost) nothing found
    assert rec.frames[0].obstacles == ()
    assert rec.frames[0].error is None


def test_unreadable_frame_counted_not_fatal():
    rng = np.random.default_rng(2)
    frames = [FrameInput("bad.png", None, error="bad.png: cannot decode"), *_frames(1, rng)]
    rec = reconstruct(frames, RIG)
    assert rec.n_skipped == 1 and rec.frames[0].error == "bad.png: cannot decode"
    assert rec.frames[1].n_points > 600


def test_interrupted_write_leaves_no_partial_file(tmp_path, monkeypatch):
    from lasercal.io import pointcloud as export

    rec = reconstruct(_frames(1, np.random.default_rng(3)), RIG)

    def boom(path, points):
        raise OSError("disk full")

    monkeypatch.setattr(export, "write_point_cloud", boom)
    with pytest.raises(OSError, match="disk full"):
        write_reconstruction(tmp_path, rec)
    # points.ply and frames.jsonl are complete; nothing half-written or temporary is left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frames.jsonl", "points.ply"]


# ---- the command -------------------------------------------------------------------------------

@pytest.fixture
def app():
    # the command alone (main.py registers every command; this test needs only this one)
    import typer

    from lasercal.cli.reconstruct import reconstruct as command

    app = typer.Typer(pretty_exceptions_enable=False)
    app.callback()(lambda: None)
    app.command()(command)
    return app


def _write_inputs(tmp_path, n=2, *, bad=False, rig=RIG):
    rng = np.random.default_rng(4)
    d = tmp_path / "in"
    d.mkdir()
    for i in range(n):
        cv2.imwrite(str(d / f"frame{i}.png"), _image(BOX, rng)[:, :, ::-1])
    if bad:
        (d / "frame9.png").write_bytes(b"not a png")
    rigfile.save_rig(tmp_path / "rig.yaml", rig)
    return d


def test_cli_writes_checked_outputs_with_poses(tmp_path, app):
    d = _write_inputs(tmp_path)
    write_poses(tmp_path / "poses.csv", Poses(frame=np.arange(2), t=np.zeros(2),
                                              x=np.array([0.0, 0.5]), y=np.zeros(2),
                                              theta=np.array([0.0, 0.1])))
    res = CliRunner().invoke(app, ["reconstruct", str(d), "--calib", str(tmp_path / "rig.yaml"),
                                   "-o", str(tmp_path / "out"), "--poses",
                                   str(tmp_path / "poses.csv"), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["frames"] == 2 and summary["skipped"] == 0 and summary["obstacles"] == 2
    assert summary["poses"] is True
    _check_outputs(tmp_path / "out")


def test_cli_skips_unreadable_frame_with_warning(tmp_path, app):
    d = _write_inputs(tmp_path, n=1, bad=True)
    res = CliRunner().invoke(app, ["reconstruct", str(d), "--calib", str(tmp_path / "rig.yaml"),
                                   "-o", str(tmp_path / "out"), "--preset", "fast", "--no-crop",
                                   "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["skipped"] == 1 and summary["frames"] == 2
    assert any("frame9.png" in w for w in summary["warnings"])


def test_cli_refuses_rig_without_laser(tmp_path, app):
    d = _write_inputs(tmp_path, n=1, rig=Rig(camera=RIG.camera))
    res = CliRunner().invoke(app, ["reconstruct", str(d), "--calib", str(tmp_path / "rig.yaml"),
                                   "-o", str(tmp_path / "out")])
    assert res.exit_code == 2
    assert "no laser plane" in res.output
    assert not (tmp_path / "out").exists()


def test_warning_names_missing_poses():
    poses = Poses(frame=np.array([0]), t=np.zeros(1), x=np.zeros(1), y=np.zeros(1),
                  theta=np.zeros(1))
    with pytest.warns(LasercalWarning, match="1 frame"):
        rec = reconstruct(_frames(2, np.random.default_rng(5)), RIG, poses=poses)
    assert rec.frames[1].pose is None


def test_cli_twin_frames_subtract_the_laser_off_view(tmp_path, app):
    rng = np.random.default_rng(6)
    d = tmp_path / "in"
    d.mkdir()
    on, off = _image(BOX, rng), _image(BOX, rng, stripe=False)
    # a red poster above the stripe, in both frames: only the off-subtraction removes it
    for img in (on, off):
        img[100:110, 200:400, 0] = 250
    cv2.imwrite(str(d / "s1_on.png"), on[:, :, ::-1])
    cv2.imwrite(str(d / "s1_off.png"), off[:, :, ::-1])
    rigfile.save_rig(tmp_path / "rig.yaml", RIG)
    res = CliRunner().invoke(app, ["reconstruct", str(d), "--calib", str(tmp_path / "rig.yaml"),
                                   "-o", str(tmp_path / "out"), "--twin-on", "_on",
                                   "--twin-off", "_off", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["frames"] == 1          # the off frame is not reconstructed
    rec = json.loads((tmp_path / "out" / "frames.jsonl").read_text().splitlines()[0])
    assert rec["file"].endswith("s1_on.png")
    # without the subtraction the poster's 200 columns are lost (ambiguous peaks): 440 points
    assert rec["n_points"] > 600
    assert len(rec["obstacles"]) == 1
    assert rec["obstacles"][0]["near_m"] == pytest.approx(1.0, abs=5e-3)
    assert rec["obstacles"][0]["n_points"] > 150            # the box spans 180 columns


def test_cli_bad_preset_is_one_line_error(tmp_path, app):
    d = _write_inputs(tmp_path, n=1)
    res = CliRunner().invoke(app, ["reconstruct", str(d), "--calib", str(tmp_path / "rig.yaml"),
                                   "-o", str(tmp_path / "out"), "--preset", "turbo"])
    assert res.exit_code == 2
    assert "preset" in res.output and "Traceback" not in res.output


def test_rendered_box_obstacle_matches_truth():
    from lasercal.frames import T_world_robot
    from lasercal.scene import Box, World
    from lasercal.sensing.reconstruct import FramePipeline
    from lasercal.sim.render import Renderer
    from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser

    # front face at robot x = 0.8 m, y from -0.10 to +0.20 m; nothing else but the floor
    world = World(boxes=(Box(center=(0.9, 0.05), size=(0.2, 0.3, 0.3), yaw=0.0, albedo=0.7),))
    T = T_world_robot(0.0, 0.0, 0.0) @ RIG.mount.T_robot_cam
    view = Renderer(RIG.camera, config=DEFAULT_RENDER).world_view(paper_laser(), world, T, rng=3)
    _, tri, fm = FramePipeline(RIG)(view.image)
    assert len(fm.obstacles) == 1
    o = fm.obstacles[0]
    # depth noise at 0.8 m: z^2 * 0.1 px / (f d) = 1.8 mm per point; the nearest of ~180 points
    # sits ~3 sigma low, plus ~1 mm of the renderer's sensor tilt (not in the camera model)
    assert o.near_m == pytest.approx(0.8, abs=0.01)
    # the box edges: one column is 1.3 mm at 0.8 m; allow a few mixed-pixel columns
    assert o.left_m == pytest.approx(0.20, abs=0.01)
    assert o.right_m == pytest.approx(-0.10, abs=0.01)
    assert not (o.left_cut or o.right_cut)
    # the box covers 0.30 m / 0.8 m * 600 px = 225 columns; the floor stripe 2.17 m out meets
    # the floor at 5 deg grazing incidence and is too dim to see: those columns have no return
    assert abs(int(fm.scan_obstacle.sum()) - 225) <= 5
    assert int((~fm.scan_hit).sum()) == 640 - int(fm.scan_obstacle.sum())


def test_cli_reads_a_video(tmp_path, app):
    path = tmp_path / "run.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (640, 480))
    if not writer.isOpened():
        pytest.skip("no MJPG video writer in this OpenCV build")
    rng = np.random.default_rng(7)
    for _ in range(3):
        writer.write(_image(BOX, rng)[:, :, ::-1].copy())
    writer.release()
    rigfile.save_rig(tmp_path / "rig.yaml", RIG)
    res = CliRunner().invoke(app, ["reconstruct", str(path), "--calib", str(tmp_path / "rig.yaml"),
                                   "-o", str(tmp_path / "out"), "--json"])
    assert res.exit_code == 0, res.output
    lines = (tmp_path / "out" / "frames.jsonl").read_text().splitlines()
    assert len(lines) == 3 and json.loads(lines[2])["file"].endswith("run.avi#000002")
    # JPEG compression costs some sub-pixel accuracy, not the box
    assert all(len(json.loads(ln)["obstacles"]) == 1 for ln in lines)


def test_cropping_to_the_sheet_changes_no_point():
    from lasercal.sensing.reconstruct import FramePipeline

    img = _image(BOX, np.random.default_rng(4))
    for preset in ("default", "fast"):
        cropped = FramePipeline(RIG, preset=preset)
        full = FramePipeline(RIG, preset=preset, crop_to_plane=False)
        # the sheet's vanishing line is row 239.5 + 600 tan 5 deg = 292, less 24 rows of margin
        assert cropped.region == (268, 480, 0, 640) and full.region is None
        (da, ta, _), (db, tb, _) = cropped(img), full(img)
        assert len(da) >= 630
        np.testing.assert_array_equal(da.uv, db.uv)
        np.testing.assert_array_equal(ta.p_cam, tb.p_cam)


def test_real_laser_range_finder_pairs_reconstruct_to_the_measured_distance(tmp_path):
    import open3d as o3d

    from lasercal.cli.main import app as main_app

    folder = SHARED / "data" / "laser_range_finder"
    if not (folder / "calibrate.yml").is_file():
        pytest.skip("../shared/data/laser_range_finder is absent")
    # the webcam's intrinsics are unpublished: an ideal 320x240 camera with the focal length the
    # known-distance fit implies for the file's 22.5 mm baseline (314 px); depth along the
    # sheet comes from the fit itself, so f mostly scales the lateral coordinate
    rigfile.save_rig(tmp_path / "cam.yaml", Rig(camera=Camera.ideal(320, 240, 314.0)))
    runner = CliRunner()
    res = runner.invoke(main_app, ["calibrate", "--camera", str(tmp_path / "cam.yaml"),
                                   "--known-distances", str(folder / "calibrate.yml"),
                                   "-o", str(tmp_path / "rig.yaml"), "-q"])
    assert res.exit_code == 0, res.output
    out = tmp_path / "out"
    res = runner.invoke(main_app, ["reconstruct", str(folder), "--calib",
                                   str(tmp_path / "rig.yaml"), "-o", str(out),
                                   "--twin-on=-b", "--twin-off=-a", "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["frames"] == 10 and summary["skipped"] == 0
    _check_outputs(out)
    lines = [json.loads(t) for t in (out / "frames.jsonl").read_text().splitlines()]
    n = {Path(rec["file"]).name: rec["n_points"] for rec in lines}
    # the stripe crosses most of the 320 columns in eight pairs; in sample1 and sample2 it lies
    # ~40 px below the sheet's vanishing line of this calibration (v0 = 119 px: with the laser
    # above the camera every point must image above it), so they give (rightly) next to nothing
    assert sum(k >= 100 for k in n.values()) == 8
    assert n["sample1-b.jpg"] < 30 and n["sample2-b.jpg"] < 30
    # sample3 is the capture behind calibrate.yml where its column 179 was measured at 180 mm
    # (elsewhere its rows differ from the file's readings by ~8 px: not the same exposure)
    frame = next(i for i, rec in enumerate(lines) if "sample3-b" in rec["file"])
    pts = o3d.t.io.read_point_cloud(str(out / "points.ply")).point
    at = (pts["frame"].numpy().ravel() == frame) & (np.abs(pts["u"].numpy().ravel() - 179) < 0.5)
    z = pts["positions"].numpy()[at, 2]
    # the fit's own worst residual is 6.4 mm; one pixel of row is z^2 / (f d) = 4.6 mm here
    assert z.size == 1 and z[0] == pytest.approx(0.180, abs=0.012)
