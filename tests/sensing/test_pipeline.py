import numpy as np
import pytest

from lasercal.errors import ConfigError, InputImageError
from lasercal.sensing.pipeline import FramePipeline, PointCollector, stripe_config
from tests.sensing.test_reconstruct import BOX, RIG, _image


def test_rendered_box_obstacle_matches_truth():
    from lasercal.frames import T_world_robot
    from lasercal.scene import Box, World
    from lasercal.sim.render import Renderer
    from lasercal.sim.render.config import DEFAULT_RENDER, paper_laser

    # front face at robot x = 0.8 m, y from -0.10 to +0.20 m; nothing else but the floor
    world = World(boxes=(Box(center=(0.9, 0.05), size=(0.2, 0.3, 0.3), yaw=0.0, albedo=0.7),))
    T = T_world_robot(0.0, 0.0, 0.0) @ RIG.mount.T_robot_cam
    view = Renderer(RIG.camera, config=DEFAULT_RENDER).world_view(paper_laser(), world, T, rng=3)
    _, tri, fm = FramePipeline(RIG)(view.image)
    assert len(fm.obstacles) == 1
    o = fm.obstacles[0]
    # depth noise at 0.8 m: z^2 * 0.1 px / (f d) = 1.8 mm per point; the nearest of ~180 points
    # sits ~3 sigma low, plus ~1 mm of the renderer's sensor tilt (not in the camera model)
    assert o.near_m == pytest.approx(0.8, abs=0.01)
    # the box edges: one column is 1.3 mm at 0.8 m; allow a few mixed-pixel columns
    assert o.left_m == pytest.approx(0.20, abs=0.01)
    assert o.right_m == pytest.approx(-0.10, abs=0.01)
    assert not (o.left_cut or o.right_cut)
    # the box covers 0.30 m / 0.8 m * 600 px = 225 columns; the floor stripe 2.17 m out meets
    # the floor at 5 deg grazing incidence and is too dim to see: those columns have no return
    assert abs(int(fm.scan_obstacle.sum()) - 225) <= 5
    assert int((~fm.scan_hit).sum()) == 640 - int(fm.scan_obstacle.sum())


def test_cropping_to_the_sheet_changes_no_point():
    img = _image(BOX, np.random.default_rng(4))
    for preset in ("default", "fast"):
        cropped = FramePipeline(RIG, preset=preset)
        full = FramePipeline(RIG, preset=preset, crop_to_plane=False)
        # the sheet's vanishing line is row 239.5 + 600 tan 5 deg = 292, less 24 rows of margin
        assert cropped.region == (268, 480, 0, 640) and full.region is None
        (da, ta, _), (db, tb, _) = cropped(img), full(img)
        assert len(da) >= 630
        np.testing.assert_array_equal(da.uv, db.uv)
        np.testing.assert_array_equal(ta.p_cam, tb.p_cam)


def test_result_names_its_parts_and_keeps_the_frame_index():
    res = FramePipeline(RIG)(_image(BOX, np.random.default_rng(5)), frame=7)
    det, tri, fm = res
    assert res.detection is det and res.tri is tri and res.frame_map is fm
    assert tri.frame == 7 and fm.frame == 7
    assert len(tri) == len(det.uv) and len(fm.obstacles) == 1


def test_twin_subtraction_recovers_the_columns_a_red_poster_hides():
    rng = np.random.default_rng(6)
    on, off = _image(BOX, rng), _image(BOX, rng, stripe=False)
    # a red poster in both frames, in the searched rows just above the stripe (rows 308-328)
    for img in (on, off):
        img[280:290, 200:400, 0] = 250
    pipe = FramePipeline(RIG)
    # without the twin the poster outshines the stripe where they share columns: its 200
    # columns are rejected as ambiguous; subtracted, it is gone
    assert int(pipe(on).tri.valid.sum()) == 440
    _, tri, fm = pipe(on, off=off)
    assert int(tri.valid.sum()) == 640
    assert len(fm.obstacles) == 1 and fm.obstacles[0].near_m == pytest.approx(1.0, abs=5e-3)


def test_orientation_reaches_detection_triangulation_and_map():
    img = _image(BOX, np.random.default_rng(7))
    assert FramePipeline(RIG).stripe_config.orientation == "auto"
    assert FramePipeline(RIG, preset="fast").stripe_config.orientation == "horizontal"
    det, tri, fm = FramePipeline(RIG, orientation="horizontal")(img)
    assert det.orientation == tri.orientation == "horizontal" and len(fm.scan_index) == 640
    # scanning rows across a horizontal stripe: every row's run is as wide as the image, so
    # (almost) nothing is accepted, and the map scans the image's 480 rows
    det, tri, fm = FramePipeline(RIG, preset="fast", orientation="vertical")(img)
    assert det.orientation == tri.orientation == "vertical" and len(fm.scan_index) == 480
    assert len(det.uv) < 10


def test_stripe_config_refuses_unknown_names():
    with pytest.raises(ConfigError, match="preset: expected one of default, fast, paper, "
                                          "steger, got 'turbo'"):
        stripe_config("turbo")
    with pytest.raises(ConfigError, match="orientation: expected one of auto, horizontal, "
                                          "vertical, got 'diagonal'"):
        FramePipeline(RIG, orientation="diagonal")
    assert stripe_config("paper", "vertical").method == "paper"


def test_frame_of_another_size_is_refused():
    small = _image(BOX, np.random.default_rng(8))[::2, ::2]
    with pytest.raises(InputImageError, match="f.png: image is 320x240 but the rig's camera is "
                                              "640x480"):
        FramePipeline(RIG)(small, name="f.png")


def test_point_collector_keeps_the_valid_points_of_every_frame_in_order():
    pipe, points = FramePipeline(RIG), PointCollector()
    rng = np.random.default_rng(9)
    tris = [pipe(_image(BOX, rng), frame=i).tri for i in (3, 5)]
    for tri in tris:
        points.add(tri)
    p_cam, uv, frame, sigma_z = points.arrays()
    n = [int(t.valid.sum()) for t in tris]
    assert frame.dtype == np.int32 and frame.tolist() == [3] * n[0] + [5] * n[1]
    np.testing.assert_array_equal(p_cam, np.concatenate([t.p_cam[t.valid] for t in tris]))
    np.testing.assert_array_equal(uv[n[0]:], tris[1].uv[tris[1].valid])
    np.testing.assert_array_equal(sigma_z[:n[0]], tris[0].sigma_z[tris[0].valid])
    empty = PointCollector().arrays()
    assert [a.shape for a in empty] == [(0, 3), (0, 2), (0,), (0,)]


def test_points_outside_the_valid_intrinsics_region_are_counted_and_warned_about():
    from dataclasses import replace

    from lasercal.errors import LasercalWarning

    img = _image(BOX, np.random.default_rng(0))
    w, h = RIG.camera.width, RIG.camera.height
    whole = FramePipeline(replace(RIG, valid_region_px=[[0, 0], [w, 0], [w, h], [0, h]]))
    n = int(whole(img).tri.valid.sum())
    assert n > 100 and whole.n_outside_valid == 0
    left = FramePipeline(replace(RIG, valid_region_px=[[0, 0], [w / 2, 0], [w / 2, h], [0, h]]))
    det, tri, _ = left(img)
    right = int(np.count_nonzero(det.uv[tri.valid, 0] > w / 2))
    assert 0 < right < n and left.n_outside_valid == right
    with pytest.warns(LasercalWarning, match=f"{right} of {n} points lie where the calibration"):
        left.finish()


def test_a_stripe_outside_the_sheets_region_is_warned_about_once():
    from lasercal.errors import LasercalWarning

    img = _image(BOX, np.random.default_rng(6))
    upside_down = np.ascontiguousarray(img[::-1, ::-1])
    pipe = FramePipeline(RIG)
    for k in range(8):
        det, _, _ = pipe(upside_down, name=f"flip{k}.png")
        assert len(det) < 10                 # the sheet's region holds no stripe
    with pytest.warns(LasercalWarning, match=r"in 5 of the 5 frame\(s\) .*first flip0.png.*"
                      "upside down"):
        pipe.finish()
    # upright frames, or a pipeline searching the whole image, raise nothing
    import warnings

    for good in (FramePipeline(RIG), FramePipeline(RIG, crop_to_plane=False)):
        good(img)
        good(upside_down if good.region is None else img)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            good.finish()
