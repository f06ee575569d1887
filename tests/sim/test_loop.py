
import numpy as np
import pytest

from lasercal.camera import Camera
from lasercal.io.worldfile import load_world
from lasercal.rig import Rig
from lasercal.scene import Box, Cylinder, RobotSpec, Target, Wall, World
from lasercal.sim.loop import SimConfig, default_sim_rig, scaled_camera, simulate
from lasercal.sim.random_worlds import random_world
from lasercal.sim.worlds import world_path

FIG11 = load_world(world_path("paper_fig11"))
TRUTH = SimConfig(sensor="truth", frame_scale=0.5, time_limit_s=40)


def _check_fig11(res):
    assert res.outcome == "reached"
    assert not any(e.kind == "collision" for e in res.events)
    # the paper's three stages in order: left around the robot, right around the chair, target
    stages = res.stages()
    i_left = stages.index("avoid_left")
    i_right = stages.index("avoid_right", i_left)
    assert "go_to_target" in stages[i_right:]
    assert res.events[-1].kind == "reached"
    # and the path they name: left of the first (y > its centre's) as it passes it, right of
    # the chair, between the two
    (x1, y1), (x2, y2) = (c.center for c in res.world.cylinders)
    x, y = res.poses[:, 0], res.poses[:, 1]
    assert np.all(y[np.abs(x - x1) < 0.05] > y1)
    assert np.all(y[np.abs(x - x2) < 0.05] < y2)


def test_paper_fig11_three_stages_with_the_exact_laser():
    _check_fig11(simulate(FIG11, config=TRUTH))


@pytest.mark.slow
def test_paper_fig11_three_stages_through_the_full_image_pipeline():
    # render -> detect_stripe -> triangulate -> frame_map -> policy -> control -> kinematics
    _check_fig11(simulate(FIG11, config=SimConfig(frame_scale=0.5, time_limit_s=40)))


def test_pipeline_obstacle_returns_lie_on_the_surfaces():
    # random world 4 as the robot saw it 4.5 s in: a wall 1-1.6 m away at a grazing angle,
    # lit by the navigation laser (power 60) so the stripe core clips white. A centre taken on
    # a flank of the colour score instead of the clipped plateau is ~2.4 px (12 cm) off, and
    # once put a quarter of the returns in front of or behind the wall: the remembered map
    # then closed passages and the policy timed out in 42 % of the random worlds
    from lasercal.frames import T_world_robot, apply_transform
    from lasercal.sensing.pipeline import FramePipeline
    from lasercal.sim.render import Renderer
    from lasercal.sim.render.config import DEFAULT_RENDER, LaserSpec

    world, pose = random_world(4), (1.005, 0.536, 1.044)
    rig = default_sim_rig()
    rig = Rig(scaled_camera(rig.camera, 0.5), rig.laser, rig.mount)
    view = Renderer(rig.camera, config=DEFAULT_RENDER.fast()).world_view(
        LaserSpec(plane=rig.laser, power=SimConfig().laser_power), world,
        T_world_robot(*pose) @ rig.mount.T_robot_cam, rng=3, stripe_truth=False)
    fm = FramePipeline(rig, preset=SimConfig().stripe_preset)(view.image)[2]
    p = fm.points_robot[~fm.point_floor]
    assert len(p) > 250
    xy = apply_transform(T_world_robot(*pose), p)[:, :2]
    off = np.abs(np.abs(xy[:, 1]) - 1.5)  # the side walls
    for cyl in world.cylinders:
        off = np.minimum(off, np.abs(np.hypot(*(xy - cyl.center).T) - cyl.radius))
    # depth noise at 1.6 m, 320x240: z^2 sigma_v / (f d) = 2.6 / (300 * 0.06) * 0.1 px = 1.4 cm
    assert np.percentile(off, 99) < 0.05


def test_pipeline_runs_at_30_hz_and_keeps_frames():
    res = simulate(FIG11, config=SimConfig(frame_scale=0.5, time_limit_s=0.4, keep_frames=4))
    assert len(res.decisions) == 12                     # 0.4 s at 30 Hz
    assert np.allclose(np.diff(res.t), 1 / 30)
    assert len(res.frames) == 3 and res.frames[0].shape == (240, 320, 3)
    assert res.outcome == "timeout"
    assert res.poses[-1, 0] > 0.05                      # it drives forward meanwhile


def test_an_obstacle_the_sheet_passes_over_is_a_collision_not_a_hang():
    # a 4 cm high box: the sheet is 0.15 m above the floor there, so the robot never sees it
    w = World(boxes=(Box((0.8, 0.0), (0.2, 0.6, 0.04)),), target=Target((3.0, 0.0)))
    res = simulate(w, config=TRUTH)
    assert res.outcome == "collision"
    assert res.events[-1].detail["with"] == "box0"


def test_target_never_seen_ends_in_timeout():
    w = World(walls=(Wall((1.5, -3.0), (1.5, 3.0)),), target=Target((3.0, 0.0)))
    res = simulate(w, config=SimConfig(sensor="truth", frame_scale=0.5, time_limit_s=5))
    assert res.outcome == "timeout"
    assert res.time_s == pytest.approx(5.0)
    assert not any(e.kind == "target_seen" for e in res.events)
    assert not any(e.kind == "collision" for e in res.events)


def test_wheel_slip_makes_odometry_drift_and_is_seeded():
    w = World(target=Target((3.0, 0.0)))
    cfg = SimConfig(sensor="truth", frame_scale=0.5, time_limit_s=3, wheel_slip=0.2, rng=4)
    a, b = simulate(w, config=cfg), simulate(w, config=cfg)
    assert np.array_equal(a.poses, b.poses)
    assert np.max(np.hypot(*(a.poses[:, :2] - a.odom[:, :2]).T)) > 1e-3


def test_dwa_reference_reaches_the_target_in_the_open():
    res = simulate(World(target=Target((2.5, 0.5))),
                   config=SimConfig(sensor="truth", planner="dwa", frame_scale=0.5,
                                    time_limit_s=30))
    assert res.outcome == "reached"
    assert set(res.decisions) <= {"dwa", "arrived"}


def test_refusals_and_camera_scaling():
    with pytest.raises(ValueError, match="overlaps cylinder0"):
        simulate(World(cylinders=(Cylinder((0.1, 0.0), 0.2),)), config=TRUTH)
    with pytest.raises(ValueError, match="no laser plane"):
        simulate(FIG11, Rig(Camera.ideal(64, 48, 60.0)), config=TRUTH)
    with pytest.raises(ValueError, match="planner"):
        SimConfig(planner="astar")  # type: ignore[arg-type]
    cam = scaled_camera(default_sim_rig().camera, 0.5)
    # pixel centres at integers: the principal point of 640x480 (319.5, 239.5) maps to 159.5
    assert (cam.width, cam.height, cam.cx, cam.fx) == (320, 240, 159.5, 300.0)
    assert RobotSpec().footprint_radius_m == 0.2


def test_a_scaled_fisheye_camera_stays_a_fisheye():
    fish = Camera(K=np.array([[300.0, 0, 319.5], [0, 300.0, 239.5], [0, 0, 1]]),
                  dist=np.array([0.05, -0.01, 0.002, 0.0]), width=640, height=480,
                  lens_model="fisheye")
    half = scaled_camera(fish, 0.5)
    assert half.lens_model == "fisheye"
    p = np.array([[0.5, 0.3, 1.0], [-0.8, 0.2, 0.6]])
    # the same ray lands on the same place of the image at either size (pixel centres scale)
    np.testing.assert_allclose((half.project(p) + 0.5) * 2 - 0.5, fish.project(p), atol=1e-9)
