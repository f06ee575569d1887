import numpy as np
import pytest
from typer.testing import CliRunner

from lasercal.camera import Camera
from lasercal.cli.main import app
from lasercal.errors import PoseFileError
from lasercal.io.rigfile import save_rig
from lasercal.io.poses import Poses, read_poses, write_poses
from lasercal.laser_plane import LaserPlane
from lasercal.rig import Rig


def test_round_trip(tmp_path):
    p = Poses(frame=np.arange(3), t=np.array([0, 1 / 30, 2 / 30]), x=np.array([0, 0.01, 0.02]),
              y=np.zeros(3), theta=np.array([0, 0.001, -0.002]))
    write_poses(tmp_path / "poses.csv", p)
    assert (tmp_path / "poses.csv").read_text().startswith("frame,t,x,y,theta\n")
    back = read_poses(tmp_path / "poses.csv")
    assert np.array_equal(back.frame, p.frame) and np.allclose(back.x, p.x, atol=1e-6)
    assert back.at(2) == pytest.approx((0.02, 0.0, -0.002))


@pytest.mark.parametrize(("text", "match"), [
    ("f,t,x\n", ":1: expected the header"),
    ("frame,t,x,y,theta\n0,0,0,0\n", ":2: expected 5 numbers"),
    ("frame,t,x,y,theta\n0.5,0,0,0,0\n", ":2: frame must be an integer"),
])
def test_bad_pose_file(tmp_path, text, match):
    (tmp_path / "p.csv").write_text(text)
    with pytest.raises(PoseFileError, match=match):
        read_poses(tmp_path / "p.csv")


HEADER = "frame,t,x,y,theta\n"


def test_a_byte_order_mark_is_accepted(tmp_path):
    (tmp_path / "p.csv").write_bytes(("\ufeff" + HEADER + "0,0,1,2,0\n").encode("utf-8"))
    assert read_poses(tmp_path / "p.csv").at(0) == (1.0, 2.0, 0.0)


@pytest.mark.parametrize(("rows", "match"), [
    ("0,0,0,0,0\n1,0.1,0,0,0\n1,0.2,0,0,0\n",
     r"p\.csv:4: frame 1 appears again \(first on line 3\)"),
    ("0,0,0,0,0\n1,0.2,0,0,0\n2,0.1,0,0,0\n",
     r"p\.csv:4: t = 0\.1 s does not follow t = 0\.2 s on line 3; times must increase"),
    ("0,0.5,0,0,0\n\n1,0.5,0,0,0\n", r"p\.csv:4: t = 0\.5 s does not follow t = 0\.5 s on line 2"),
    ("0,0,100000000,0,0\n", r"p\.csv:2: x = 1e\+08 m is beyond the limit of 100000 m"),
    ("0,0,0,-200000.5,0\n", r"p\.csv:2: y = -200000 m is beyond the limit"),
    ("-1,0,0,0,0\n", r"p\.csv:2: frame -1 is outside 0\.\.2147483647"),
    ("1e20,0,0,0,0\n", r"p\.csv:2: frame 1e\+20 is outside"),
    ("0,nan,0,0,0\n", r"p\.csv:2: frame must be an integer and all values finite"),
])
def test_inconsistent_or_absurd_poses_are_refused(tmp_path, rows, match):
    (tmp_path / "p.csv").write_text(HEADER + rows)
    with pytest.raises(PoseFileError, match=match) as info:
        read_poses(tmp_path / "p.csv")
    assert "\n" not in str(info.value)


def test_poses_at_the_bound_are_accepted(tmp_path):
    (tmp_path / "p.csv").write_text(HEADER + "0,0,100000,-100000,0\n")
    assert read_poses(tmp_path / "p.csv").at(0)[:2] == (1e5, -1e5)


def test_non_utf8_pose_file_is_refused(tmp_path):
    (tmp_path / "p.csv").write_bytes(HEADER.encode() + b"0,0,0,0,\xff\n")
    with pytest.raises(PoseFileError, match=r"p\.csv: not UTF-8 text"):
        read_poses(tmp_path / "p.csv")


def test_cli_refuses_a_pose_at_1e8_in_one_line(tmp_path):
    # this pose used to reach open3d's voxel grid and fail there with a RuntimeError
    save_rig(tmp_path / "rig.yaml", Rig(Camera.ideal(64, 48, 60.0),
                                        LaserPlane.from_tilt_baseline(0.1, 0.06)))
    (tmp_path / "p.csv").write_text(HEADER + "0,0,100000000,0,0\n")
    res = CliRunner().invoke(app, ["reconstruct", str(tmp_path / "f.png"), "--calib",
                                   str(tmp_path / "rig.yaml"), "--poses", str(tmp_path / "p.csv"),
                                   "-o", str(tmp_path / "out")])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "p.csv:2: x = 1e+08 m is beyond the limit" in lines[0]
    assert not (tmp_path / "out").exists()
