"""Tests of lasercal.calib.pipeline: where the corner cache goes."""

from __future__ import annotations

import shutil

import pytest

from lasercal.calib.pipeline import CORNER_CACHE_NAME, run_calibration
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
