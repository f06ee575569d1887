"""Tests of lasercal.calib.pipeline: where the corner cache goes."""

from __future__ import annotations

import shutil

import cv2
import numpy as np
import pytest

from lasercal.calib.pipeline import CORNER_CACHE_NAME, run_calibration
from lasercal.errors import InputImageError
from lasercal.io import rigfile
from lasercal.scene import Checkerboard
from tests._paths import CALIB_DATA

BOARD = Checkerboard(cols=9, rows=6, square_m=0.025, margin_m=0.02)
VIEWS = ("view_00.png", "view_01.png", "view_02.png", "view_04.png")


# four views: fewer than the recommended ten, and the image corners are not covered
@pytest.mark.filterwarnings("ignore::lasercal.errors.LasercalWarning")
def test_corner_cache_goes_to_the_report_or_the_user_cache_never_beside_the_images(
        tmp_path, monkeypatch):
    views = tmp_path / "views"
    views.mkdir()
    for name in VIEWS:
        shutil.copy(CALIB_DATA / "checkerboard" / name, views / name)
    xdg = tmp_path / "xdg"
    monkeypatch.setenv("XDG_CACHE_HOME", str(xdg))
    first = run_calibration(board=BOARD, checkerboard=views)
    again = run_calibration(board=BOARD, checkerboard=views)
    assert first.views is not None and first.views.n_cached == 0
    assert again.views is not None and again.views.n_cached == len(VIEWS)
    assert sorted(p.name for p in views.iterdir()) == list(VIEWS)  # nothing beside the images
    assert len(list((xdg / "lasercal").glob("corners-*.npz"))) == 1
    # another folder gets a file of its own; without XDG_CACHE_HOME it is under ~/.cache
    other = tmp_path / "other"
    shutil.copytree(views, other)
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    run_calibration(board=BOARD, checkerboard=other)
    assert len(list((tmp_path / "home" / ".cache" / "lasercal").glob("corners-*.npz"))) == 1
    assert len(list((xdg / "lasercal").glob("corners-*.npz"))) == 1
    # with a report folder the cache is there; an explicit path or None is obeyed
    run_calibration(board=BOARD, checkerboard=views, report=tmp_path / "report")
    assert (tmp_path / "report" / CORNER_CACHE_NAME).is_file()
    run_calibration(board=BOARD, checkerboard=views, cache=tmp_path / "mine.npz")
    assert (tmp_path / "mine.npz").is_file()
    uncached = run_calibration(board=BOARD, checkerboard=other, cache=None)
    assert uncached.views is not None and uncached.views.n_cached == 0
    assert sorted(p.name for p in other.iterdir()) == list(VIEWS)


def _png_claiming(path, width: int, height: int) -> None:
    """A tiny valid PNG whose header (with a correct CRC) claims ``width`` x ``height``."""
    import struct
    import zlib

    import cv2
    import numpy as np

    ok, buf = cv2.imencode(".png", np.zeros((8, 8), np.uint8))
    data = bytearray(buf.tobytes())
    data[16:24] = struct.pack(">II", width, height)          # IHDR width and height
    data[29:33] = struct.pack(">I", zlib.crc32(bytes(data[12:29])))
    path.write_bytes(bytes(data))


def test_a_decompression_bomb_among_the_views_is_skipped_before_decoding(tmp_path):
    from lasercal.calib.pipeline import detect_views

    views_dir = tmp_path / "views"
    views_dir.mkdir()
    for src in sorted((CALIB_DATA / "checkerboard").glob("view_0[0-4].png")):
        shutil.copy(src, views_dir / src.name)
    _png_claiming(views_dir / "bomb.png", 40000, 40000)
    from lasercal.errors import LasercalWarning

    with pytest.warns(LasercalWarning, match="bomb.png: image is 40000x40000"):
        views = detect_views(sorted(views_dir.iterdir()), Checkerboard())
    skipped = dict(views.skipped)
    bomb = next(v for n, v in skipped.items() if n.endswith("bomb.png"))
    assert "40000x40000" in bomb and "not decoded" in bomb
    # the real views are used as they are without the bomb
    alone = detect_views(sorted(p for p in views_dir.iterdir() if p.name != "bomb.png"),
                         Checkerboard())
    assert sum(c is not None for c in views.corners_uv) == \
        sum(c is not None for c in alone.corners_uv) >= 4


@pytest.mark.filterwarnings("ignore::lasercal.errors.LasercalWarning")
def test_a_failed_laser_part_returns_the_camera_rig_and_the_reason(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    views, stripes = tmp_path / "views", tmp_path / "stripes"
    views.mkdir()
    stripes.mkdir()
    for name in VIEWS:
        shutil.copy(CALIB_DATA / "checkerboard" / name, views / name)
    cv2.imwrite(str(stripes / "pose_00_on.png"), np.zeros((240, 320), np.uint8))
    cv2.imwrite(str(stripes / "pose_00_off.png"), np.zeros((240, 320), np.uint8))
    run = run_calibration(board=BOARD, checkerboard=views, stripes=stripes)
    assert run.rig is not None and run.rig.laser is None and run.laser is None
    assert run.laser_error is not None and "320x240" in run.laser_error
    assert run.summary["laser_error"] == run.laser_error and "camera" in run.summary
    # intrinsics reused, none fitted here: nothing to keep, the error is raised
    rig = tmp_path / "rig.yaml"
    rigfile.save_rig(rig, run.rig)
    with pytest.raises(InputImageError, match="320x240"):
        run_calibration(board=BOARD, camera=rig, stripes=stripes)
