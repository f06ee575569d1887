from pathlib import Path

import cv2
import numpy as np
import pytest

from lasercal.errors import InputImageError, LasercalWarning
from lasercal.sensing.images import (
    TWIN_CONVENTIONS,
    expand_inputs,
    find_twin,
    iter_images,
    load_image,
    pair_twins,
)
from tests._paths import SHARED_DATA

DATA = SHARED_DATA


def _rgb(seed: int, shape=(12, 16)) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (*shape, 3), dtype=np.uint8)


def _write(path: Path, rgb: np.ndarray) -> Path:
    assert cv2.imwrite(str(path), rgb[:, :, ::-1])
    return path


def test_load_image_returns_rgb_order(tmp_path):
    rgb = np.zeros((4, 5, 3), np.uint8)
    rgb[..., 0] = 200  # red only
    img = load_image(_write(tmp_path / "red.png", rgb))
    assert img.dtype == np.uint8 and img.shape == (4, 5, 3)
    np.testing.assert_array_equal(img, rgb)
    assert img.flags.c_contiguous


def test_load_image_expands_grey(tmp_path):
    gray = np.arange(20, dtype=np.uint8).reshape(4, 5)
    cv2.imwrite(str(tmp_path / "g.png"), gray)
    img = load_image(tmp_path / "g.png")
    assert img.shape == (4, 5, 3)
    np.testing.assert_array_equal(img[..., 1], gray)


def test_load_image_errors_name_the_file(tmp_path):
    with pytest.raises(InputImageError, match="nope.png: no such file"):
        load_image(tmp_path / "nope.png")
    bad = tmp_path / "broken.jpg"
    bad.write_bytes(b"not an image at all")
    with pytest.raises(InputImageError, match="broken.jpg: cannot decode"):
        load_image(bad)
    with pytest.raises(InputImageError, match="is a folder"):
        load_image(tmp_path)


def test_expand_inputs_natural_order_globs_and_folders(tmp_path):
    for name in ("s10.png", "s2.png", "s1.png"):
        _write(tmp_path / name, _rgb(0))
    (tmp_path / "notes.txt").write_text("x")
    names = [p.name for p in expand_inputs(tmp_path)]
    assert names == ["s1.png", "s2.png", "s10.png"]
    names = [p.name for p in expand_inputs(str(tmp_path / "s1*.png"))]
    assert names == ["s1.png", "s10.png"]
    # a file given twice (folder, then itself) appears once
    assert len(expand_inputs([tmp_path, tmp_path / "s2.png"])) == 3
    with pytest.raises(InputImageError, match="missing.png: no such file"):
        expand_inputs(tmp_path / "missing.png")
    with pytest.raises(InputImageError, match="no image or video files"):
        expand_inputs(str(tmp_path / "*.bmp"))


def test_iter_images_warns_and_counts_an_unreadable_frame(tmp_path):
    _write(tmp_path / "a1.png", _rgb(1))
    (tmp_path / "a2.png").write_bytes(b"garbage")
    _write(tmp_path / "a3.png", _rgb(3))
    with pytest.warns(LasercalWarning, match="a2.png: cannot decode"):
        items = list(iter_images(tmp_path))
    assert [Path(i.name).name for i in items] == ["a1.png", "a2.png", "a3.png"]
    assert [i.image is None for i in items] == [False, True, False]
    assert items[1].error is not None
    np.testing.assert_array_equal(items[2].image, _rgb(3))
    with pytest.raises(InputImageError, match="a2.png"):
        list(iter_images(tmp_path, on_error="raise"))


def test_iter_images_reads_a_video_frame_by_frame(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (32, 24))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write MJPG video")
    for i in range(5):
        frame = np.zeros((24, 32, 3), np.uint8)
        frame[:, :, 2] = 40 * i  # BGR: red grows frame by frame
        writer.write(frame)
    writer.release()
    items = list(iter_images(path))
    assert [i.frame_index for i in items] == [0, 1, 2, 3, 4]
    assert items[3].name.endswith("clip.avi#000003")
    # RGB order: the red channel carries the ramp (JPEG compression: a few DN)
    reds = [float(i.image[..., 0].mean()) for i in items]
    assert np.allclose(reds, [0, 40, 80, 120, 160], atol=6)
    assert all(float(i.image[..., 2].mean()) < 6 for i in items)


def test_pair_twins_default_and_other_conventions(tmp_path):
    paths = [tmp_path / n for n in ("x_on.png", "x_off.png", "y_on.png", "z.png", "w_off.jpg",
                                    "w_on.png")]
    r = pair_twins(paths)
    assert [(a.name, b.name) for a, b in r.pairs] == [("w_on.png", "w_off.jpg"),
                                                     ("x_on.png", "x_off.png")]
    assert sorted(p.name for p in r.unpaired) == ["y_on.png", "z.png"]
    on, off = TWIN_CONVENTIONS["b_a"]
    r = pair_twins([tmp_path / "s1-b.jpg", tmp_path / "s1-a.jpg", tmp_path / "s2-a.jpg"],
                   on=on, off=off)
    assert [(a.name, b.name) for a, b in r.pairs] == [("s1-b.jpg", "s1-a.jpg")]
    assert [p.name for p in r.unpaired] == ["s2-a.jpg"]
    with pytest.raises(ValueError, match="two different"):
        pair_twins(paths, on="_on", off="_on")
    with pytest.raises(ValueError, match="both '_on' frames"):
        pair_twins([tmp_path / "x_on.png", tmp_path / "x_on.jpg"])


def test_find_twin_on_disk(tmp_path):
    on = _write(tmp_path / "v_on.png", _rgb(4))
    assert find_twin(on) is None
    off = _write(tmp_path / "v_off.png", _rgb(5))
    assert find_twin(on) == off
    assert find_twin(off) is None  # an off frame has no off twin


def test_laser_range_finder_set_pairs_completely():
    folder = DATA / "laser_range_finder"
    if not folder.is_dir():
        pytest.skip("../shared/data is absent")
    r = pair_twins(expand_inputs(str(folder / "*.jpg")), on="-b", off="-a")
    # the set is 10 complete pairs (data README); natural order puts sample10 last
    assert len(r.pairs) == 10 and r.unpaired == ()
    assert r.pairs[-1][0].name == "sample10-b.jpg"
