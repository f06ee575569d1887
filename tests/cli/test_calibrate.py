import json

import cv2
import numpy as np
import pytest
import typer
import yaml
from tests.calib.test_board import render_views
from typer.testing import CliRunner

from lasercal.calib.pipeline import CORNER_CACHE_NAME
from lasercal.cli._common import handle_errors
from lasercal.cli.calibrate import calibrate
from lasercal.io.outdir import MANIFEST_NAME, output_folder
from tests._paths import CALIB_DATA, SHARED_DATA
from tests.cli._faults import folder_files, kill_at, siblings

DATA = SHARED_DATA


@pytest.fixture(autouse=True)
def _user_cache_in_tmp(tmp_path, monkeypatch):
    """A run without --report caches corners in $XDG_CACHE_HOME: keep it out of the home."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg-cache"))


@pytest.fixture(scope="module")
def app():
    app = typer.Typer()
    app.command()(handle_errors(calibrate))
    return app


@pytest.fixture(scope="module")
def views_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("views")
    for i, v in enumerate(render_views(8)):
        img = v.image if i % 2 else cv2.cvtColor(v.image, cv2.COLOR_RGB2GRAY)  # colour and gray
        ext = "png" if i < 6 else "jpg"
        cv2.imwrite(str(folder / f"view{i}.{ext}"), img[..., ::-1] if img.ndim == 3 else img)
    return folder


def _invoke(app, *args):
    return CliRunner().invoke(app, [str(a) for a in args])


def test_calibrates_rendered_views_and_reuses_cached_corners(app, views_dir, tmp_path):
    out, report = tmp_path / "rig.yaml", tmp_path / "report"
    r = _invoke(app, "-c", views_dir, "--board", "9x6", "--square", "0.025", "-o", out,
                "--report", report, "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    cam = doc["summary"]["camera"]
    assert cam["n_views"] == 8 and cam["n_images"] == 8 and cam["n_cached"] == 0
    # renderer: ~0.05 px corner noise; 0.3 px would mean a broken detector or solver
    assert cam["rms_px"] < 0.3
    # QVGA, f = 300 px, 8 views: fx within 1 % (sigma is ~0.1 %), principal point within 3 px
    assert abs(cam["intrinsics"]["fx"] - 300.0) < 3.0
    assert abs(cam["intrinsics"]["cx"] - 159.5) < 3.0
    for name in ("summary.json", "per_view_error.png", "residuals.png", "coverage.png"):
        assert (report / name).is_file(), name
    rig = yaml.safe_load(out.read_text())
    assert rig["camera_quality"]["rms_px"] == pytest.approx(cam["rms_px"])
    assert set(rig["camera_quality"]["std"]) >= {"fx", "fy", "cx", "cy", "k1"}
    again = _invoke(app, "-c", views_dir, "-o", out, "--report", report, "--free-k3", "--json")
    assert again.exit_code == 0, again.output
    cam2 = json.loads(again.stdout)["summary"]["camera"]
    assert cam2["n_cached"] == 8  # no detection on the re-run
    assert "k3" in cam2["std"]


def test_summary_table_names_the_key_figures(app, views_dir, tmp_path):
    r = _invoke(app, "-c", f"{views_dir}/*.png", "-o", tmp_path / "rig.yaml", "--no-cache")
    assert r.exit_code == 0, r.output
    for key in ("views used", "6 of 6", "RMS reprojection error", "cross-validation", "fx", "cy",
                "projection 1-sigma", "rig written to"):
        assert key in r.stdout, key
    rig = yaml.safe_load((tmp_path / "rig.yaml").read_text())
    assert len(rig["valid_intrinsics_region"]) >= 3
    unc = rig["camera_quality"]["projection_uncertainty"]
    assert 0 < unc["centre_px"] <= unc["worst_image_px"]
    quiet = _invoke(app, "-c", views_dir, "-o", tmp_path / "rig2.yaml", "--no-cache", "-q")
    assert quiet.exit_code == 0 and quiet.stdout == ""


def test_a_board_one_corner_short_is_named_with_the_real_size(app, views_dir, tmp_path):
    import warnings

    from lasercal.calib.pipeline import _warn_if_inside_a_larger_board
    from lasercal.errors import LasercalWarning
    from lasercal.scene import Checkerboard

    # found in too few views: the error names the size that is there
    r = _invoke(app, "-c", views_dir, "--board", "8x6", "-o", tmp_path / "rig.yaml",
                "--no-cache")
    assert r.exit_code == 2
    assert "found in only" in r.stderr and "try --board 9x6" in r.stderr
    # found inside a larger board: a warning names it; the whole board gives none
    from lasercal.calib.board import detect_board

    views = [str(p) for p in sorted(views_dir.glob("*.png"))]
    whole = [(p, detect_board(cv2.imread(p), Checkerboard(9, 6, 0.025)).corners_uv)
             for p in views]
    part = [(p, c.reshape(6, 9, 2)[:, :8].reshape(-1, 2)) for p, c in whole]
    with pytest.warns(LasercalWarning, match=r"goes on past the 8x6 corners found \(. of . "
                      r"views checked\): if the board is 9x6, give --board 9x6"):
        _warn_if_inside_a_larger_board(part, Checkerboard(8, 6, 0.025))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _warn_if_inside_a_larger_board(whole, Checkerboard(9, 6, 0.025))


def test_a_view_whose_corners_went_in_two_rounds_is_one_row():
    from lasercal.cli.calibrate import _camera_rows

    cam = {"std": {}, "n_views": 5, "n_images": 6, "rms_px": 0.1, "intrinsics": {},
           "per_view_rms_px": {"a.png": 0.1}, "skipped_images": [],
           "dropped": [{"view": "a.png", "what": "corners", "n": 2, "corners": [3, 7],
                        "reason": "residual above 0.30 px"},
                       {"view": "b.png", "what": "view", "n": 1, "reason": "RMS 2.00 px"},
                       {"view": "a.png", "what": "corners", "n": 1, "corners": [9],
                        "reason": "residual above 0.25 px"}],
           "dropped_corners": {"a.png": [3, 7, 9]}}
    rows = [r for r in _camera_rows(cam) if r[0].startswith("dropped")]
    assert rows == [("dropped view", "b.png", "RMS 2.00 px"),
                    ("dropped corners", "a.png (3)", "3, 7, 9: residual above 0.25 px (in 2 "
                     "rounds)")]


def test_wrong_board_size_hints_at_inner_corners(app, views_dir, tmp_path):
    out = tmp_path / "rig.yaml"
    r = _invoke(app, "-c", views_dir, "--board", "10x7", "-o", out, "--no-cache")
    assert r.exit_code == 2
    assert "no 10x7 checkerboard" in r.stderr and "view0.png" in r.stderr
    assert "9x6" in r.stderr and "INNER" in r.stderr
    assert "Traceback" not in r.output
    assert not out.exists()


def test_too_few_views_and_corrupt_files(app, views_dir, tmp_path):
    folder = tmp_path / "few"
    folder.mkdir()
    for name in ("view0.png", "view1.png"):
        (folder / name).write_bytes((views_dir / name).read_bytes())
    (folder / "broken.png").write_bytes(b"\x89PNG not really")
    out = tmp_path / "rig.yaml"
    r = _invoke(app, "-c", folder, "-o", out, "--no-cache")
    assert r.exit_code == 2
    assert "broken.png" in r.stderr  # the warning names the corrupt file
    assert "only 2 of 3" in r.stderr and "at least 3" in r.stderr
    assert not out.exists()


def test_mixed_sizes_name_the_odd_file(app, views_dir, tmp_path):
    folder = tmp_path / "mixed"
    folder.mkdir()
    for i in range(3):
        (folder / f"a{i}.png").write_bytes((views_dir / f"view{i}.png").read_bytes())
    cv2.imwrite(str(folder / "b.png"), np.zeros((100, 120), np.uint8))
    r = _invoke(app, "-c", folder, "-o", tmp_path / "rig.yaml", "--no-cache")
    assert r.exit_code == 2
    assert "b.png" in r.stderr and "120x100" in r.stderr and "320x240" in r.stderr


def test_bad_arguments_exit_2_without_a_rig(app, views_dir, tmp_path):
    out = tmp_path / "rig.yaml"
    cases = [("-c", tmp_path / "missing", "-o", out),
             ("-c", views_dir, "--board", "nine", "-o", out),
             ("-c", views_dir, "-o", tmp_path / "nofolder" / "rig.yaml"),
             ("-o", out),
             ("-c", views_dir, "--detector", "magic", "-o", out)]
    for args in cases:
        r = _invoke(app, *args, "--no-cache")
        assert r.exit_code == 2, (args, r.output)
        assert r.stderr.strip().count("\n") == 0, r.stderr  # one line
        assert not out.exists()


def test_real_views_all_used_with_low_rms(app, tmp_path):
    folder = DATA / "opencv_right"
    if not folder.is_dir():
        pytest.skip("../shared/data/opencv_right is absent")
    r = _invoke(app, "-c", folder, "--board", "9x6", "--square", "0.025",
                "-o", tmp_path / "rig.yaml", "--report", tmp_path / "rep", "--json")
    assert r.exit_code == 0, r.output
    cam = json.loads(r.stdout)["summary"]["camera"]
    dropped = {d["view"] for d in cam["dropped"] if d["what"] == "view"}
    assert cam["n_views"] + len(dropped) + len(cam["skipped_images"]) == 13
    assert all(d["reason"] for d in cam["dropped"])
    assert cam["n_views"] == 13  # measured: every view is good
    assert cam["rms_px"] < 0.3  # the bar; measured 0.18 px


def test_help_says_inner_corners(app):
    r = _invoke(app, "--help")
    assert r.exit_code == 0
    assert "INNER" in r.stdout and "corners" in r.stdout


@pytest.mark.slow
def test_laser_plane_from_stripes_then_reused_intrinsics(app, views_dir, tmp_path):
    from tests.calib.test_board import BOARD, CAM, board_pose

    from lasercal.sim.render import Renderer
    from lasercal.sim.render.config import paper_laser

    stripes = tmp_path / "stripes"
    stripes.mkdir()
    renderer, laser = Renderer(CAM), paper_laser(tilt_deg=5.0, baseline_m=0.06)
    for i, (tilt, centre) in enumerate([((20, 0), (0.5, 0.6)), ((-15, 10), (0.5, 0.65)),
                                        ((10, -20), (0.45, 0.6)), ((25, 15), (0.55, 0.62))]):
        T = board_pose(CAM, BOARD, tilt_deg=tilt, centre=centre, z=0.45 + 0.05 * i)
        for name, spec in (("on", laser), ("off", None)):
            img = renderer.board_view(spec, BOARD, T, rng=10 * i + (name == "on")).image
            cv2.imwrite(str(stripes / f"p{i}_{name}.png"), img[..., ::-1])
    out = tmp_path / "rig.yaml"
    r = _invoke(app, "-c", views_dir, "--stripes", stripes, "-o", out, "--no-cache", "--json")
    assert r.exit_code == 0, r.output
    las = json.loads(r.stdout)["summary"]["laser"]
    # the laser fit's own budget is the laser issue's; here: the plane reached the rig file,
    # within 0.5 deg and 3 mm of the rendered one (gross plumbing errors are degrees off)
    assert abs(las["tilt_deg"] - 5.0) < 0.5 and abs(las["baseline_m"] - 0.06) < 3e-3
    rig = yaml.safe_load(out.read_text())
    assert "laser_plane" in rig and "camera_quality" in rig
    out2 = tmp_path / "rig2.yaml"
    r2 = _invoke(app, "--camera", out, "--stripes", stripes, "-o", out2, "--json")
    assert r2.exit_code == 0, r2.output
    assert json.loads(r2.stdout)["summary"]["camera"]["reused"] is True
    rig2 = yaml.safe_load(out2.read_text())
    assert rig2["camera_matrix"] == rig["camera_matrix"]


# ---- the report folder is one unit ----

def test_report_of_an_earlier_laser_run_leaves_no_stale_plot(app, views_dir, tmp_path):
    report = tmp_path / "report"
    with output_folder(report, command="calibrate") as tmp:   # an earlier laser-only report
        for name in ("summary.json", "laser_residuals.png", "laser_loo_miss.png"):
            (tmp / name).write_text("earlier")
    r = _invoke(app, "-c", views_dir, "-o", tmp_path / "rig.yaml", "--report", report, "-q")
    assert r.exit_code == 0, r.output
    assert sorted(folder_files(report)) == sorted([
        MANIFEST_NAME, CORNER_CACHE_NAME, "coverage.png", "per_view_error.png",
        "projection_uncertainty.png", "residuals.png", "summary.json"])


def test_interrupted_report_leaves_the_earlier_report_and_rig(app, views_dir, tmp_path,
                                                              monkeypatch):
    report, rig = tmp_path / "report", tmp_path / "rig.yaml"
    r = _invoke(app, "-c", views_dir, "-o", rig, "--report", report, "-q")
    assert r.exit_code == 0, r.output
    before, rig_before = folder_files(report), rig.read_bytes()
    kill = kill_at(monkeypatch, "lasercal.plots.calibration.plot_residuals")
    r = _invoke(app, "-c", views_dir, "-o", rig, "--report", report, "--free-k3", "-q")
    assert r.exit_code == 130 and r.stderr.strip() == "error: interrupted"
    assert kill.new is None and folder_files(report) == before and siblings(report) == []
    assert rig.read_bytes() == rig_before                     # the rig is written last


def test_a_foreign_report_folder_is_refused_without_force(app, views_dir, tmp_path):
    report = tmp_path / "report"
    report.mkdir()
    (report / "notes.md").write_text("mine")
    r = _invoke(app, "-c", views_dir, "-o", tmp_path / "rig.yaml", "--report", report, "-q")
    assert r.exit_code == 2 and "lasercal did not write it" in r.stderr
    assert r.stderr.strip().count("\n") == 0 and not (tmp_path / "rig.yaml").exists()
    assert folder_files(report) == {"notes.md": b"mine"}


# ---- the rig's resolution meets the images' ----

def test_stripes_of_another_resolution_than_the_rig_are_refused(app, tmp_path):
    stripes = tmp_path / "stripes"
    stripes.mkdir()
    for src in sorted((CALIB_DATA / "stripes").glob("pose_0[0-3]_o*.png")):
        img = cv2.imread(str(src))
        cv2.imwrite(str(stripes / src.name), cv2.resize(img, (320, 240)))
    out = tmp_path / "rig.yaml"
    r = _invoke(app, "--camera", CALIB_DATA / "rig.yaml", "--stripes", stripes, "-o", out, "-q")
    assert r.exit_code == 2, r.output
    assert r.stderr.strip().count("\n") == 0, r.stderr  # one line
    assert "pose_00_on.png: image is 320x240" in r.stderr and "640x480" in r.stderr
    assert not out.exists()


def test_known_distances_of_another_resolution_than_the_rig_are_refused(app, tmp_path):
    known = tmp_path / "known.yaml"
    known.write_text(yaml.safe_dump({"image_width": 320, "image_height": 240, "points": [
        [160, 150, 300], [160, 130, 450], [160, 120, 600], [160, 115, 800]]}))
    out = tmp_path / "rig.yaml"
    r = _invoke(app, "--camera", CALIB_DATA / "rig.yaml", "--known-distances", known, "-o", out)
    assert r.exit_code == 2, r.output
    assert "320x240" in r.stderr and "640x480" in r.stderr and "known.yaml" in r.stderr
    assert not out.exists()


def test_camera_part_is_written_when_the_laser_part_fails(app, tmp_path):
    stripes = tmp_path / "stripes"
    stripes.mkdir()
    for i in range(3):  # the rig's size, but no board and no stripe to find
        for kind in ("on", "off"):
            cv2.imwrite(str(stripes / f"pose_{i:02d}_{kind}.png"), np.zeros((480, 640), np.uint8))
    out, report = tmp_path / "rig.yaml", tmp_path / "report"
    r = _invoke(app, "-c", CALIB_DATA / "checkerboard", "--stripes", stripes, "-o", out,
                "--report", report, "-q")
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and r.stderr.strip().count("\n") == 0, r.stderr
    assert f"camera calibration written to {out}" in lines[0]
    assert "laser calibration failed" in lines[0]
    rig = yaml.safe_load(out.read_text())
    assert "camera_matrix" in rig and "camera_quality" in rig and "laser_plane" not in rig
    summary = json.loads((report / "summary.json").read_text())
    assert "camera" in summary and "laser" not in summary and summary["laser_error"]


@pytest.mark.parametrize("color", ["green", "blue"])
def test_a_green_or_blue_laser_calibrates_from_the_cli_and_the_rig_records_it(app, tmp_path,
                                                                              color):
    from dataclasses import replace

    from tests.calib.test_board import BOARD, CAM, board_pose

    from lasercal.io import rigfile
    from lasercal.sim.render import Renderer
    from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser

    camera = tmp_path / "cam.yaml"
    rigfile.save_rig(camera, rigfile.Rig(camera=CAM))
    rgb = {"green": (0.15, 1.0, 0.2), "blue": (0.2, 0.15, 1.0)}[color]
    laser = replace(paper_laser(tilt_deg=5.0, baseline_m=0.06), color_rgb=rgb)
    stripes = tmp_path / "stripes"
    stripes.mkdir()
    renderer = Renderer(CAM, config=DEFAULT_RENDER.fast())
    for i, (tilt, centre) in enumerate([((20, 0), (0.5, 0.6)), ((-15, 10), (0.5, 0.65)),
                                        ((10, -20), (0.45, 0.6)), ((25, 15), (0.55, 0.62))]):
        T = board_pose(CAM, BOARD, tilt_deg=tilt, centre=centre, z=0.45 + 0.05 * i)
        img = renderer.board_view(laser, BOARD, T, rng=i).image  # single images, no twins
        cv2.imwrite(str(stripes / f"p{i}.png"), img[..., ::-1])
    out = tmp_path / "rig.yaml"
    r = _invoke(app, "--camera", camera, "--stripes", stripes, "-o", out, "--json")
    assert r.exit_code == 0, r.output
    las = json.loads(r.stdout)["summary"]["laser"]
    assert las["laser_color"]["color"] == color and las["laser_color"]["source"] == "chroma"
    assert abs(las["tilt_deg"] - 5.0) < 0.5 and abs(las["baseline_m"] - 0.06) < 3e-3
    assert rigfile.load_rig(out).laser_color == color
    wrong = _invoke(app, "--camera", camera, "--stripes", stripes, "-o", tmp_path / "w.yaml",
                    "--color", "red")
    assert wrong.exit_code == 2
    assert f"looks {color}, not red; give --color {color}" in wrong.stderr


def test_lens_and_aspect_options_reach_the_solve(app, views_dir, tmp_path):
    fixed = _invoke(app, "-c", views_dir, "-o", tmp_path / "a.yaml", "--no-cache", "--json",
                    "--fix-aspect")
    assert fixed.exit_code == 0, fixed.output
    k = json.loads(fixed.stdout)["summary"]["camera"]["intrinsics"]
    assert k["fx"] == pytest.approx(k["fy"], rel=1e-12)
    fish = _invoke(app, "-c", views_dir, "-o", tmp_path / "f.yaml", "--no-cache", "--json",
                   "--lens", "fisheye")
    assert fish.exit_code == 0, fish.output
    assert yaml.safe_load((tmp_path / "f.yaml").read_text())["distortion_model"] == "equidistant"
    bad = _invoke(app, "-c", views_dir, "-o", tmp_path / "b.yaml", "--lens", "fisheye",
                  "--rational")
    assert bad.exit_code == 2 and len(bad.stderr.strip().splitlines()) == 1
