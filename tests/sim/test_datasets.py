"""Rendered data sets: the spec, the layout, the truth files, and calib_data/'s reproducibility."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import typer
import yaml
from typer.testing import CliRunner

from lasercal.cli._common import handle_errors
from lasercal.cli.render import render
from lasercal.errors import WorldFileError
from lasercal.io.poses import read_poses
from lasercal.sim.datasets import load_dataset_spec, load_dataset_truth, render_dataset
from tests._paths import CALIB_DATA

CALIB = CALIB_DATA

TINY = {
    "format_version": 1,
    "seed": 7,
    "camera": {"width": 160, "height": 120, "fx": 150.0, "dist": [-0.1, 0, 0, 0, 0]},
    "laser": {"tilt_deg": 6.0, "baseline_m": 0.05},
    "mount": {"height_m": 0.2},
    "board": {"cols": 5, "rows": 4, "square_m": 0.03},
    "checkerboard": {"n_views": 2, "distance_m": [0.5, 0.6], "max_tilt_deg": 20},
    "stripes": {"n_poses": 1, "distance_m": [0.4, 0.5], "max_tilt_deg": 15},
    "sequence": {"n_frames": 2, "world": {"cylinders": [{"center": [1.0, 0.0], "radius": 0.2}]}},
}


def _write_spec(tmp_path: Path, spec: dict) -> Path:
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def test_tiny_dataset_layout_and_truth(tmp_path):
    out = tmp_path / "out"
    summary = render_dataset(_write_spec(tmp_path, TINY), out)
    assert (summary.n_views, summary.n_stripe_pairs, summary.n_frames) == (2, 1, 2)
    for f in ("checkerboard/view_00.png", "checkerboard/view_01.png", "stripes/pose_00_off.png",
              "stripes/pose_00_on.png", "sequence/frame_000.png", "sequence/frame_001.png",
              "sequence/poses.csv", "rig.yaml"):
        assert (out / f).is_file(), f
    assert cv2.imread(str(out / "checkerboard/view_00.png"), cv2.IMREAD_UNCHANGED).ndim == 2
    on = cv2.imread(str(out / "stripes/pose_00_on.png"))[..., ::-1]
    off = cv2.imread(str(out / "stripes/pose_00_off.png"))[..., ::-1]
    truth = load_dataset_truth(out / "stripes")
    # the lit mask is where the on image is redder than the off one (noise is ~1-2 DN)
    redder = on[..., 0].astype(int) - off[..., 0].astype(int) > 20
    assert truth["lit"].shape == (1, 120, 160)
    assert redder[truth["lit"][0]].mean() > 0.8 and truth["lit"][0][redder].mean() > 0.5
    assert len(truth["stripe_uv"]) > 10 and np.all(truth["stripe_pose"] == 0)
    # depth decodes to metres (uint16 mm): the board's centre is 0.4-0.5 m away
    d = truth["depth_m"][0]
    assert 0.35 < np.median(d[np.isfinite(d)]) < 0.55
    poses = read_poses(out / "sequence/poses.csv")
    assert len(poses) == 2 and poses.x[1] > poses.x[0]
    seq = load_dataset_truth(out / "sequence")
    assert seq["surface_id"].shape == (2, 120, 160) and "cylinder0" in seq["surface_names"]


def test_subset_reproduces_full_run(tmp_path):
    spec = _write_spec(tmp_path, TINY)
    render_dataset(spec, tmp_path / "full")
    render_dataset(spec, tmp_path / "part", only={"checkerboard": [1]})
    a = load_dataset_truth(tmp_path / "full/checkerboard")
    b = load_dataset_truth(tmp_path / "part/checkerboard")
    np.testing.assert_array_equal(a["T_cam_board"][1], b["T_cam_board"][0])
    np.testing.assert_array_equal(a["corners_uv"][1], b["corners_uv"][0])
    img_a = cv2.imread(str(tmp_path / "full/checkerboard/view_01.png"), cv2.IMREAD_UNCHANGED)
    img_b = cv2.imread(str(tmp_path / "part/checkerboard/view_01.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(img_a, img_b)


def test_committed_calib_data_regenerates():
    assert (CALIB / "spec.yaml").is_file(), "calib_data/spec.yaml is missing"
    if not (CALIB / "sequence" / "truth.npz").is_file():
        pytest.fail("calib_data/ is not generated: run `lasercal render calib_data/spec.yaml "
                    "-o calib_data`")


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory):
    out = tmp_path_factory.mktemp("calib_regen")
    if not (CALIB / "sequence" / "truth.npz").is_file():
        pytest.skip("calib_data/ not generated")
    render_dataset(CALIB / "spec.yaml", out,
                   only={"checkerboard": [3], "stripes": [2], "sequence": [7]})
    return out


@pytest.mark.parametrize(("part", "index", "image"), [
    ("checkerboard", 3, "view_03.png"), ("stripes", 2, "pose_02_on.png"),
    ("sequence", 7, "frame_007.png")])
def test_regenerated_subset_matches_committed_truth(regenerated, part, index, image):
    old, new = load_dataset_truth(CALIB / part), load_dataset_truth(regenerated / part)
    assert old["seed"] == new["seed"] and old["camera"] == new["camera"]
    assert old["laser_plane"] == new["laser_plane"]
    pose_key = "T_world_cam" if part == "sequence" else "T_cam_board"
    np.testing.assert_allclose(new[pose_key][0], old[pose_key][index], atol=1e-12)
    if part != "sequence":
        np.testing.assert_allclose(new["corners_uv"][0], old["corners_uv"][index], atol=1e-9)
    np.testing.assert_array_equal(new["depth_m"][0], old["depth_m"][index])
    if part != "checkerboard":
        key = "stripe_pose" if part == "stripes" else "stripe_frame"
        np.testing.assert_allclose(new["stripe_uv"], old["stripe_uv"][old[key] == index],
                                   atol=1e-9)
        np.testing.assert_array_equal(new["lit"][0], old["lit"][index])
    # images: identical on the machine that made them; another CPU's float rounding may move
    # a value across a quantisation step (1 DN) at a few pixels
    a = cv2.imread(str(CALIB / part / image), cv2.IMREAD_UNCHANGED).astype(int)
    b = cv2.imread(str(regenerated / part / image), cv2.IMREAD_UNCHANGED).astype(int)
    assert np.abs(a - b).max() <= 1 and np.mean(a != b) < 1e-3


def test_calib_data_is_small():
    if not (CALIB / "sequence" / "truth.npz").is_file():
        pytest.skip("calib_data/ not generated")
    size = sum(p.stat().st_size for p in CALIB.rglob("*") if p.is_file())
    assert size < 30e6


@pytest.mark.parametrize(("edit", "match"), [
    (lambda s: s["camera"].pop("fx"), r"camera\.fx is missing"),
    (lambda s: s["laser"].update(tilt_deg="steep"), r"laser\.tilt_deg expected a finite number"),
    (lambda s: s.update(colour=1), r"colour is not a known key"),
    (lambda s: s["render"].update(speckle_contrast=3.0), "speckle_contrast"),
    (lambda s: s["checkerboard"].update(distance_m=[0.5]), r"checkerboard\.distance_m expected 2"),
])
def test_bad_specs_are_refused(tmp_path, edit, match):
    spec = json.loads(json.dumps({**TINY, "render": {}}))
    edit(spec)
    with pytest.raises(WorldFileError, match=match):
        load_dataset_spec(_write_spec(tmp_path, spec))


def test_cli_render_json_and_errors(tmp_path):
    app = typer.Typer()
    app.command()(handle_errors(render))
    runner = CliRunner()
    tiny = {**TINY, "checkerboard": {"n_views": 1, "distance_m": [0.5, 0.6]},
            "sequence": {"n_frames": 0}}
    res = runner.invoke(app, [str(_write_spec(tmp_path, tiny)), "-o", str(tmp_path / "o"),
                              "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["checkerboard_views"] == 1 and summary["stripe_pairs"] == 1
    assert summary["sequence_frames"] == 0 and not (tmp_path / "o" / "sequence").exists()
    bad = {**TINY, "camera": {"width": 160}}
    res = runner.invoke(app, [str(_write_spec(tmp_path, bad)), "-o", str(tmp_path / "p")])
    assert res.exit_code == 2
    assert "camera.height is missing" in res.output and "Traceback" not in res.output
