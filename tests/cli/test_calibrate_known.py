"""``lasercal calibrate --known-distances`` as a user runs it: manifests of images, YAML rows."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import typer
import yaml
from typer.testing import CliRunner

from lasercal.cli._common import handle_errors
from lasercal.cli.calibrate import calibrate
from lasercal.cli.reconstruct import reconstruct
from lasercal.io import rigfile
from lasercal.rig import Rig
from tests._paths import CALIB_DATA, SHARED, SHARED_DATA
from tests.calib.rendered_walls import (
    BASELINE_M,
    CAMERAS,
    HOUSING_M,
    TILT_DEG,
    render_walls,
    true_hfov_deg,
    write_manifest,
)

CHECK_OUTPUTS = SHARED / "tools" / "check_outputs.py"


@pytest.fixture(autouse=True)
def _user_cache_in_tmp(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg-cache"))


@pytest.fixture(scope="module")
def app():
    app = typer.Typer()
    app.command()(handle_errors(calibrate))
    return app


@pytest.fixture(scope="module")
def walls(tmp_path_factory):
    """Rendered walls at 0.3..2 m (ideal 320x240 camera, laser on/off twins) and their manifest."""
    return write_manifest(tmp_path_factory.mktemp("walls"), render_walls("ideal", twins=True))


def _invoke(app, *args):
    return CliRunner().invoke(app, [str(a) for a in args])


def _one_error_line(r) -> str:
    assert r.exit_code == 2, r.output
    assert r.stderr.strip().count("\n") == 0, r.stderr
    return r.stderr


def _median_depth(ply) -> float:
    """Median z of the points in ``points.ply`` (binary: x y z u v float, frame int, sigma_z)."""
    data = ply.read_bytes()
    start = data.index(b"end_header\n") + len(b"end_header\n")
    dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("u", "<f4"), ("v", "<f4"),
                      ("frame", "<i4"), ("sigma_z", "<f4")])
    return float(np.median(np.frombuffer(data[start:], dtype=dtype)["z"]))


def test_manifest_without_intrinsics_writes_an_approximate_rig_that_reconstruct_uses(
        app, walls, tmp_path):
    out = tmp_path / "rig.yaml"
    hfov = true_hfov_deg(CAMERAS["ideal"])
    r = _invoke(app, "--known-distances", walls, "--hfov-deg", f"{hfov:.6f}", "-o", out, "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["summary"]["camera"]["approximate"] is True
    assert any("camera is approximate" in w for w in doc["warnings"])
    las = doc["summary"]["laser"]
    # the renders' truth: 3 deg, 50 mm, distances measured 25 mm short; bounds as in
    # tests/calib/test_known_distance_images.py (twice the errors of 5 render seeds)
    assert abs(las["tilt_deg"] - TILT_DEG) < 0.1 and abs(las["baseline_m"] - BASELINE_M) < 2.5e-3
    assert abs(las["offset_m"] - HOUSING_M) < 15e-3 and las["loo_rms_mm"] < 25.0
    assert len(las["loo_mm"]) == 7 and las["labels"][0] == "manifest.csv:2"
    rig = yaml.safe_load(out.read_text())
    assert rig["provenance"]["camera_approximate"] is True
    assert rig["provenance"]["hfov_deg"] == pytest.approx(hfov)
    assert rig["image_width"] == 320 and rig["camera_matrix"]["data"][2] == 159.5
    if CHECK_OUTPUTS.is_file():
        res = subprocess.run([sys.executable, str(CHECK_OUTPUTS), "rig", str(out)],
                             capture_output=True, text=True)
        assert res.returncode == 0, res.stdout + res.stderr
    # reconstruct a wall at a distance the calibration did not see
    frames = tmp_path / "frames"
    frames.mkdir()
    cv2.imwrite(str(frames / "wall.png"),
                render_walls("ideal", twins=False, distances_m=(0.85,))[0][0][..., ::-1])
    rec = typer.Typer()
    rec.callback()(lambda: None)
    rec.command()(handle_errors(reconstruct))
    res = CliRunner().invoke(rec, ["reconstruct", str(frames), "--calib", str(out), "-o",
                                   str(tmp_path / "rec"), "-q"])
    assert res.exit_code == 0, res.output
    # at 0.85 m one row pixel is z^2 / B = 48 mm of depth; the rows are good to ~0.1 px: 1 %
    assert abs(_median_depth(tmp_path / "rec" / "points.ply") - 0.85) < 0.0085


def test_manifest_without_intrinsics_or_field_of_view_asks_for_one(app, walls, tmp_path):
    out = tmp_path / "rig.yaml"
    err = _one_error_line(_invoke(app, "--known-distances", walls, "-o", out))
    assert "manifest.csv: no intrinsics" in err and "--hfov-deg" in err and "--camera" in err
    assert not out.exists()


def test_a_bad_manifest_row_exits_2_with_one_line(app, walls, tmp_path):
    bad = tmp_path / "bad.csv"  # elsewhere: the images named by absolute path
    lines = [ln if i == 0 else f"{walls.parent}/{ln}"
             for i, ln in enumerate(walls.read_text().splitlines())]
    lines.insert(2, f"{walls.parent / 'nowhere.png'},0.5,120,200")  # line 3 of the manifest
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "rig.yaml"
    err = _one_error_line(_invoke(app, "--known-distances", bad, "--hfov-deg", "56", "-o", out))
    assert "bad.csv:3:" in err and "nowhere.png: no such file" in err
    assert not out.exists()
    missing_column = tmp_path / "cols.csv"
    missing_column.write_text("image,u_min,u_max\nwall0_on.png,120,200\n")
    err = _one_error_line(_invoke(app, "--known-distances", missing_column, "--hfov-deg", "56",
                                  "-o", out))
    assert "cols.csv:1: no 'distance_m' column" in err


def test_manifest_images_of_another_size_than_the_camera_are_refused(app, walls, tmp_path):
    out = tmp_path / "rig.yaml"
    err = _one_error_line(_invoke(app, "--camera", CALIB_DATA / "rig.yaml", "--known-distances",
                                  walls, "-o", out))
    assert "manifest.csv:2: wall0_on.png is 320x240 but the camera is 640x480" in err
    assert not out.exists()


def test_manifest_with_intrinsics_and_a_given_offset(app, walls, tmp_path):
    camera = tmp_path / "camera.yaml"
    rigfile.save_rig(camera, Rig(camera=CAMERAS["ideal"]))
    out = tmp_path / "rig.yaml"
    r = _invoke(app, "--camera", camera, "--known-distances", walls, "--distance-offset",
                str(HOUSING_M), "-o", out)
    assert r.exit_code == 0, r.output
    for key in ("laser tilt", "distance offset z0", "25.00 mm", "given",
                "leave-one-out manifest.csv:2", "rig written to"):
        assert key in r.stdout, key
    rig = rigfile.load_laser_rig(out)
    # the offset given exactly removes its correlation with alpha and d: over 5 render seeds
    # the errors reached 0.023 deg and 0.43 mm (half the fitted-offset ones); bounds twice that
    assert abs(np.rad2deg(rig.laser.tilt) - TILT_DEG) < 0.05
    assert abs(rig.laser.baseline - BASELINE_M) < 1.0e-3
    assert "camera_approximate" not in rig.provenance


def test_field_of_view_and_offset_options_are_checked(app, walls, tmp_path):
    out = tmp_path / "rig.yaml"
    err = _one_error_line(_invoke(app, "--camera", CALIB_DATA / "rig.yaml", "--known-distances",
                                  walls, "--hfov-deg", "60", "-o", out))
    assert "--hfov-deg 60 with --camera" in err
    err = _one_error_line(_invoke(app, "--known-distances", walls, "--hfov-deg", "60",
                                  "--distance-offset", "2cm", "-o", out))
    assert "--distance-offset '2cm'" in err
    assert _invoke(app, "--known-distances", walls, "--hfov-deg", "200", "-o", out).exit_code == 2
    assert not out.exists()


def test_typed_rows_still_work_and_report_the_offset(app, tmp_path):
    calib = SHARED_DATA / "laser_range_finder" / "calibrate.yml"
    if not calib.is_file():
        pytest.skip("../shared/data is absent")
    out = tmp_path / "rig.yaml"
    r = _invoke(app, "--known-distances", calib, "--hfov-deg", "60", "-o", out, "--json")
    assert r.exit_code == 0, r.output
    las = json.loads(r.stdout)["summary"]["laser"]
    assert las["model"] == "image_row" and las["offset_rule"].startswith("fitted (5 distinct")
    assert las["labels"][2] == "distances[179]" and len(las["loo_mm"]) == 6
    assert las["baseline_m"] < 0  # the laser above the camera there
    # the table says what B is, in pixel-metres
    shown = _invoke(app, "--known-distances", calib, "--hfov-deg", "60", "-o",
                    tmp_path / "again.yaml").stdout
    assert "laser B (row = v0 + B / z)" in shown and "px·m" in shown


def test_help_documents_both_formats(app):
    r = CliRunner().invoke(app, ["--help"], env={"COLUMNS": "200"})
    assert r.exit_code == 0
    for key in ("image,distance_m", "u_min,u_max", "v_min,v_max", "NAME-a", "readings",
                "points", "--hfov-deg", "--distance-offset", "camera_approximate"):
        assert key in r.stdout, key
