import numpy as np
import pytest

from lasercal.camera import Camera
from lasercal.errors import RigFileError
from lasercal.io.rigfile import dumps_rig, load_rig, loads_rig, save_rig
from lasercal.rig import Rig

FISHEYE = Camera(K=[[300.0, 0, 322.0], [0, 301.0, 238.0], [0, 0, 1]],
                 dist=[0.05, -0.02, 0.01, -0.003], lens_model="fisheye")


def test_fisheye_rig_round_trips_as_ros_equidistant(tmp_path):
    path = tmp_path / "rig.yaml"
    save_rig(path, Rig(camera=FISHEYE))
    text = path.read_text()
    assert "distortion_model: equidistant" in text
    cam = load_rig(path).camera
    assert cam.lens_model == "fisheye"
    np.testing.assert_array_equal(cam.dist, FISHEYE.dist)
    np.testing.assert_array_equal(cam.K, FISHEYE.K)
    uv = [[10.0, 20.0], [600.0, 400.0]]
    np.testing.assert_array_equal(cam.rays(uv), FISHEYE.rays(uv))


def test_equidistant_needs_four_coefficients_and_others_keep_their_reading():
    text = dumps_rig(Rig(camera=FISHEYE))
    five = text.replace("data: [0.05, -0.02, 0.01, -0.003]", "data: [0.05, -0.02, 0.01, -0.003, 0]")
    five = five.replace("cols: 4", "cols: 5")
    with pytest.raises(RigFileError, match="has 5 values, expected 4 for the equidistant"):
        loads_rig(five, source="r.yaml")
    # the same five values under plumb_bob are a pinhole lens, as before
    cam = loads_rig(five.replace("equidistant", "plumb_bob")).camera
    assert cam.lens_model == "pinhole" and cam.dist.size == 5


def test_opencv_export_names_the_fisheye_model(tmp_path):
    import cv2

    from lasercal.io.rigfile import save_rig_opencv
    from lasercal.laser_plane import LaserPlane

    laser = LaserPlane.from_tilt_baseline(np.deg2rad(5.0), 0.06)
    keys = {}
    for name, cam in (("fisheye", FISHEYE), ("pinhole", Camera.ideal(640, 480, 600.0))):
        path = tmp_path / f"{name}.yaml"
        save_rig_opencv(path, Rig(camera=cam, laser=laser))
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        keys[name] = list(fs.root().keys())
        if name == "fisheye":
            # a consumer tells cv2.fisheye's k1..k4 from the pinhole k1, k2, p1, p2
            assert fs.getNode("distortion_model").string() == "equidistant"
            assert fs.getNode("fisheye_model").real() == 1
            np.testing.assert_array_equal(fs.getNode("distortion_coefficients").mat().ravel(),
                                          FISHEYE.dist)
        fs.release()
    # the pinhole file keeps exactly its keys
    assert keys["pinhole"] == ["image_width", "image_height", "camera_matrix",
                               "distortion_coefficients", "laser_plane_normal",
                               "laser_plane_offset_m"]
    assert keys["fisheye"] == keys["pinhole"][:2] + ["distortion_model", "fisheye_model"] + \
        keys["pinhole"][2:]
