"""`lasercal calibrate --lens fisheye`: fisheye intrinsics and the laser plane from stripes."""

import json

import cv2
import numpy as np
import pytest
import typer
import yaml
from typer.testing import CliRunner

from lasercal.calib.stripe_points import stripe_board_poses
from lasercal.cli._common import handle_errors
from lasercal.cli.calibrate import calibrate
from lasercal.sim.render import Renderer
from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser
from tests.calib.test_board import BOARD, POSES, board_pose
from tests.calib.test_laser_fisheye import DEPTHS, FISH

#: board views toward the image's corners too, so the fisheye's coefficients are determined
_CORNER_POSES = [((20, -20), 0, 0.5, (0.25, 0.3)), ((-20, 20), 0, 0.5, (0.75, 0.7)),
                 ((25, 25), 0, 0.5, (0.7, 0.3)), ((-25, -25), 0, 0.5, (0.3, 0.7))]


@pytest.fixture(autouse=True)
def _user_cache_in_tmp(tmp_path, monkeypatch):
    """A run without --report caches corners in $XDG_CACHE_HOME: keep it out of the home."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg-cache"))


def _invoke(*args):
    app = typer.Typer()
    app.command()(handle_errors(calibrate))
    return CliRunner().invoke(app, [str(a) for a in args])


def _render_inputs(tmp_path):
    """Twelve fisheye board views and five laser on/off pairs (fast renders), as PNG folders."""
    views, stripes = tmp_path / "views", tmp_path / "stripes"
    views.mkdir()
    stripes.mkdir()
    renderer = Renderer(FISH, config=DEFAULT_RENDER.fast())
    rng = np.random.default_rng(0)
    for i, (tilt, spin, z, centre) in enumerate(POSES + _CORNER_POSES):
        # at 0.6 of the pinhole views' depths the board spans as many pixels at f = 300 px
        T = board_pose(FISH, BOARD, tilt_deg=tilt, spin_deg=spin, z=0.6 * z, centre=centre)
        img = renderer.board_view(None, BOARD, T, rng=rng).image
        cv2.imwrite(str(views / f"view{i}.png"), img[..., ::-1])
    laser = paper_laser(tilt_deg=5.0, baseline_m=0.06)
    for i, T in enumerate(stripe_board_poses(FISH, laser.plane, BOARD, n_poses=5,
                                             depth_range_m=DEPTHS, rng=11)):
        for name, spec in (("on", laser), ("off", None)):
            img = renderer.board_view(spec, BOARD, T, rng=10 * i + (name == "on")).image
            cv2.imwrite(str(stripes / f"p{i}_{name}.png"), img[..., ::-1])
    return views, stripes


@pytest.mark.slow
def test_fisheye_intrinsics_and_laser_plane_from_stripes(tmp_path):
    views, stripes = _render_inputs(tmp_path)
    out = tmp_path / "rig.yaml"
    r = _invoke("-c", views, "--stripes", stripes, "-o", out, "--no-cache", "--json",
                "--lens", "fisheye")
    assert r.exit_code == 0, r.output
    summary = json.loads(r.stdout)["summary"]
    las = summary["laser"]
    # the pinhole CLI test's bounds: the plane reached the rig file within 0.5 deg and 3 mm of
    # the rendered one (gross plumbing errors are degrees off)
    assert abs(las["tilt_deg"] - 5.0) < 0.5 and abs(las["baseline_m"] - 0.06) < 3e-3
    assert las["std"]["includes_intrinsics"] is True
    rig = yaml.safe_load(out.read_text())
    assert rig["distortion_model"] == "equidistant"
    assert "laser_plane" in rig and "camera_quality" in rig
    # the fisheye rig reused for a laser-only run
    out2 = tmp_path / "rig2.yaml"
    r2 = _invoke("--camera", out, "--stripes", stripes, "-o", out2, "--json")
    assert r2.exit_code == 0, r2.output
    assert json.loads(r2.stdout)["summary"]["camera"]["reused"] is True
    rig2 = yaml.safe_load(out2.read_text())
    assert rig2["distortion_model"] == "equidistant"
    assert rig2["camera_matrix"] == rig["camera_matrix"] and "laser_plane" in rig2
