import cv2
import numpy as np
import pytest

from lasercal.errors import ConfigError
from lasercal.sensing.detect_run import detect_frames, write_detection
from lasercal.sensing.reconstruct import FrameInput, iter_frames
from lasercal.sim.stripe_image import stripe_image
from tests._paths import CALIB_DATA, SHARED_DATA

STRIPES = CALIB_DATA / "stripes"
HORUS = SHARED_DATA / "horus_laser"


def _rgb(path):
    return cv2.imread(str(path))[:, :, ::-1].copy()


@pytest.mark.parametrize("twin", [None, ("_on", "_off")])
def test_finds_the_stripe_on_the_board(twin):
    # pose_00: the stripe crosses the board; with the twin the scene is subtracted
    frames = iter_frames([STRIPES / "pose_00_on.png", STRIPES / "pose_00_off.png"] if twin
                         else [STRIPES / "pose_00_on.png"], twin=twin)
    run = detect_frames(frames)
    assert len(run.frames) == 1 and run.n_skipped == 0
    det = run.frames[0].detection
    assert det is not None and len(det) > 200
    assert np.all(det.sigma_px > 0)
    summary = run.summary()
    assert summary["frames_with_stripe"] == 1 and summary["centres"] == len(det)
    assert summary["scanline_fraction"] == pytest.approx(len(det) / det.n_scanlines)
    assert summary["per_frame"][0]["orientation"] == det.orientation


def _green_stripe(centre_v):
    # the red laser's image with the red and green channels swapped: a green laser
    return np.ascontiguousarray(stripe_image(centre_v, height=80, noise=2.0, rng=3)[..., [1, 0, 2]])


def test_green_stripe_found_with_green_not_red():
    truth = np.linspace(30.0, 45.0, 120)
    frame = FrameInput("green.png", _green_stripe(truth))
    green = detect_frames([frame], color="green").frames[0].detection
    assert green is not None and len(green) == 120
    # the centres are the drawn ones (noise 2 DN on a 150 DN profile: well under 0.2 px)
    assert np.abs(green.uv[:, 1] - truth[green.uv[:, 0].astype(int)]).max() < 0.2
    red = detect_frames([frame], color="red").frames[0].detection
    assert red is not None and len(red) == 0


def test_white_scores_intensity():
    img = np.repeat(stripe_image(np.full(60, 20.0), height=40, green=1.0)[..., :1], 3, axis=2)
    run = detect_frames([FrameInput("white.png", img)], color="white")
    assert run.config.color == "gray" and run.frames[0].n_found == 60


def test_skipped_frame_is_counted():
    run = detect_frames([FrameInput("bad.png", None, error="not a png")])
    summary = run.summary()
    assert summary["skipped"] == 1 and summary["found_per_frame"] is None
    assert summary["scanline_fraction"] is None and run.first_error == "not a png"


def test_refuses_unknown_color_and_overlay_every(tmp_path):
    with pytest.raises(ConfigError, match="color: expected one of red, green, blue, white"):
        detect_frames([], color="purple")
    with pytest.raises(ConfigError, match="overlay_every"):
        write_detection(tmp_path, [], overlay_every=0)


def test_write_detection_files(tmp_path):
    img = stripe_image(np.full(50, 20.3), height=40)
    frames = [FrameInput(f"run/f{i}.png", img) for i in range(3)]
    frames.append(FrameInput("v.mp4#000007", img))
    run, files = write_detection(tmp_path, frames, overlay_every=2)
    names = sorted(f.relative_to(tmp_path).as_posix() for f in files)
    assert names == ["centres.csv", "overlays/f0.png", "overlays/f2.png", "summary.json"]
    rows = (tmp_path / "centres.csv").read_text().splitlines()
    assert rows[0] == "frame,file,u,v,sigma_px" and len(rows) == 1 + 4 * 50
    overlay = cv2.imread(str(tmp_path / "overlays" / "f0.png"))[:, :, ::-1]
    # the centre row 20 is marked green on every column, the background row 0 is not
    assert (overlay[20] == (0, 255, 0)).all() and (overlay[0] == img[0]).all()
    assert run.summary()["frames_with_stripe"] == 4


@pytest.mark.skipif(not HORUS.is_dir(), reason="needs the horus_laser real data")
@pytest.mark.parametrize("with_off", [False, True])
def test_horus_vertical_stripe(with_off):
    # a vertical stripe on a 960x1280 portrait frame: one centre per row
    frame = FrameInput("laser.png", _rgb(HORUS / "laser.png"),
                       _rgb(HORUS / "laser_background.png") if with_off else None)
    for orientation in ("vertical", None):
        det = detect_frames([frame], orientation=orientation).frames[0].detection
        assert det is not None and det.orientation == "vertical"
        assert len(det) >= 1000 and det.n_scanlines == 1280
