import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from lasercal.camera import Camera
from lasercal.errors import RigFileError
from lasercal.frames import Mount
from lasercal.io import rigfile
from lasercal.laser_plane import LaserPlane
from lasercal.rig import Rig


def _rig() -> Rig:
    cam = Camera(K=[[601.5, 0, 318.2], [0, 600.9, 242.7], [0, 0, 1]],
                 dist=[-0.21, 0.07, 0.0004, -0.0003, 0.0], width=640, height=480, name="front")
    plane = LaserPlane.from_tilt_baseline(np.deg2rad(5.2), 0.0612, np.deg2rad(0.4))
    cov = np.diag([np.deg2rad(0.01) ** 2, 0.0001 ** 2, np.deg2rad(0.02) ** 2])
    return Rig(camera=cam, laser=plane, mount=Mount(height_m=0.25, x_m=0.1, pitch_rad=0.02),
               laser_cov=cov, camera_quality={"rms_px": 0.12, "per_view_rms_px": [0.1, 0.14]},
               laser_quality={"rms_mm": 0.05}, provenance={"tool": "lasercal 0.1.0"})


def test_round_trip(tmp_path):
    path = tmp_path / "rig.yaml"
    rig = _rig()
    rigfile.save_rig(path, rig)
    back = rigfile.load_rig(path)
    assert np.allclose(back.camera.K, rig.camera.K)
    assert np.allclose(back.camera.dist, rig.camera.dist)
    assert back.camera.name == "front" and (back.camera.width, back.camera.height) == (640, 480)
    assert np.allclose(back.laser.n, rig.laser.n, atol=1e-15)
    assert np.isclose(back.laser.k, rig.laser.k, atol=1e-15)
    assert back.mount == rig.mount
    assert np.allclose(back.laser_cov, rig.laser_cov)
    assert back.camera_quality == rig.camera_quality and back.provenance == rig.provenance
    assert not list(tmp_path.glob(".*tmp*"))  # the temporary file was renamed away


def test_file_has_exactly_the_ros_camera_info_keys(tmp_path):
    path = tmp_path / "rig.yaml"
    rigfile.save_rig(path, _rig())
    y = yaml.safe_load(path.read_text())
    for key in ("image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
                "distortion_coefficients", "rectification_matrix", "projection_matrix"):
        assert key in y
    assert y["distortion_model"] == "plumb_bob"
    assert y["projection_matrix"]["rows"] == 3 and y["projection_matrix"]["cols"] == 4
    assert np.isclose(y["laser_plane"]["tilt_deg"], 5.2)


def test_shared_checker_accepts_the_rig_file(tmp_path, shared_dir):
    path = tmp_path / "rig.yaml"
    rigfile.save_rig(path, _rig())
    out = subprocess.run([sys.executable, str(shared_dir / "tools" / "check_outputs.py"), "rig",
                          str(path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_camera_only_rig_and_hand_written_tilt_baseline(tmp_path):
    path = tmp_path / "rig.yaml"
    rig = _rig()
    rigfile.save_rig(path, Rig(camera=rig.camera))
    assert rigfile.load_rig(path).laser is None
    y = yaml.safe_load(path.read_text())
    y["laser_plane"] = {"tilt_deg": 5.0, "baseline_m": 0.06}
    path.write_text(yaml.safe_dump(y))
    plane = rigfile.load_rig(path).laser
    assert np.isclose(np.rad2deg(plane.tilt), 5.0) and np.isclose(plane.baseline, 0.06)


def _break(y, key):
    *parents, last = key.split(".")
    for p in parents:
        y = y[p]
    return y, last


@pytest.mark.parametrize(("key", "value", "match"), [
    ("image_width", None, "image_width is missing"),
    ("image_width", -3, "image_width is -3, expected a positive integer"),
    ("camera_matrix", None, "camera_matrix is missing"),
    ("camera_matrix.rows", 2, "camera_matrix is 2x3, expected 3x3"),
    ("camera_matrix.data", [1, 2, 3], "camera_matrix.data has 3 values, expected 9"),
    ("distortion_coefficients.data", [0.1, "x", 0, 0, 0],
     "distortion_coefficients.data has a value"),
    ("laser_plane.normal", [0.0, 1.0], "laser_plane.normal has 2 values, expected 3"),
    ("laser_plane.normal", [0.0, 0.0, 0.0], "laser_plane.normal is zero"),
    ("laser_plane.normal", [0.0, float("nan"), 1.0], "laser_plane.normal has a value that is not"),
    ("laser_plane.offset_m", float("inf"), "laser_plane.offset_m is inf, expected a finite number"),
    ("laser_plane.offset_m", None, "laser_plane.offset_m is missing"),
    ("laser_plane.tilt_deg", 9.0, "laser_plane.tilt_deg is 9.0 but the normal"),
    ("mount.height_m", "high", "mount.height_m is 'high'"),
])
def test_every_bad_rig_gets_its_error(tmp_path, key, value, match):
    path = tmp_path / "rig.yaml"
    rigfile.save_rig(path, _rig())
    y = yaml.safe_load(path.read_text())
    parent, last = _break(y, key)
    if value is None:
        del parent[last]
    else:
        parent[last] = value
    path.write_text(yaml.safe_dump(y))
    with pytest.raises(RigFileError, match=match.replace("(", r"\(").replace("[", r"\[")):
        rigfile.load_rig(path)


@pytest.mark.parametrize(("text", "match"), [("[1, 2]", "mapping"), ("a: [1,", "not valid YAML")])
def test_not_a_rig(tmp_path, text, match):
    path = tmp_path / "rig.yaml"
    path.write_text(text)
    with pytest.raises(RigFileError, match=match):
        rigfile.load_rig(path)
    with pytest.raises(RigFileError, match="cannot read"):
        rigfile.load_rig(tmp_path / "absent.yaml")


def test_opencv_export_reads_back(tmp_path):
    path = tmp_path / "rig_opencv.yaml"
    rig = _rig()
    rigfile.save_rig_opencv(path, rig)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert np.allclose(fs.getNode("camera_matrix").mat(), rig.camera.K)
    assert np.allclose(fs.getNode("distortion_coefficients").mat().ravel(), rig.camera.dist)
    assert np.allclose(fs.getNode("laser_plane_normal").mat().ravel(), rig.laser.n)
    assert np.isclose(fs.getNode("laser_plane_offset_m").real(), rig.laser.k)
    fs.release()
