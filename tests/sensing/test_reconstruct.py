import json
import subprocess
import sys

import numpy as np
import pytest

from lasercal.camera import Camera
from lasercal.errors import LasercalWarning
from lasercal.frames import Mount
from lasercal.io.poses import Poses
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


def test_warning_names_missing_poses():
    poses = Poses(frame=np.array([0]), t=np.zeros(1), x=np.zeros(1), y=np.zeros(1),
                  theta=np.zeros(1))
    with pytest.warns(LasercalWarning, match="1 frame"):
        rec = reconstruct(_frames(2, np.random.default_rng(5)), RIG, poses=poses)
    assert rec.frames[1].pose is None
