"""replay_sequence with recorded poses instead of dead reckoning; CommandComparer."""

import numpy as np
import pytest

from lasercal.errors import ConfigError, PoseFileError
from lasercal.frames import robot_to_world_xy
from lasercal.io.poses import Poses, read_poses
from lasercal.nav.control import WheelCommand
from lasercal.nav.kinematics import DriveSpec
from lasercal.nav.replay import CommandComparer, commands_csv, replay_sequence
from tests._paths import CALIB_DATA
from tests.nav.test_replay import RIG, _frames

POSES = read_poses(CALIB_DATA / "sequence" / "poses.csv")


def test_recorded_poses_replace_dead_reckoning(tmp_path):
    seen = []
    held = replay_sequence(_frames(), RIG, poses=POSES, on_frame=lambda *a: seen.append(a))
    # _frames() has an unreadable frame at input position 3: the later frames keep their
    # input position as the pose file's frame, as reconstruct matches them
    inputs = [0, 1, 2, 4, 5, 6, 7, 8, 9, 10, 11, 12]
    want = np.column_stack([POSES.x, POSES.y, POSES.theta])[inputs]
    assert held.poses_recorded and held.n_frames == 12
    np.testing.assert_array_equal(held.poses, want)
    np.testing.assert_array_equal(held.path, want)
    np.testing.assert_array_equal(held.final_pose, want[-1])
    np.testing.assert_array_equal([s[5] for s in seen], want)
    assert held.path_decisions == tuple(f.decision.kind.value for f in held.frames)
    # every frame's obstacle points are placed with its recorded pose
    placed = [robot_to_world_xy(want[k], s[2].frame_map.points_robot[
        ~s[2].frame_map.point_floor, :2]) for k, s in enumerate(seen)]
    np.testing.assert_array_equal(held.points_world, np.concatenate(placed))
    # streamed: the same files; trajectory.csv is the recorded pose of each frame, no origin
    streamed = replay_sequence(_frames(), RIG, poses=POSES, out_dir=tmp_path)
    assert (tmp_path / "commands.csv").read_text() == commands_csv(held)
    assert (tmp_path / "trajectory.csv").read_text() == "step,x,y,theta\n" + "".join(
        f"{i},{p[0]:.5f},{p[1]:.5f},{p[2]:.5f}\n" for i, p in enumerate(want))
    np.testing.assert_array_equal(streamed.path, held.path)
    np.testing.assert_array_equal(streamed.obstacle_map, held.obstacle_map)


def test_recorded_poses_change_the_memory_not_the_frames():
    dead = replay_sequence(_frames(), RIG)
    rec = replay_sequence(_frames(), RIG, poses=POSES)
    assert not dead.poses_recorded and dead.poses.shape == (13, 3)
    # the frames are seen alike; where they are placed differs (the robot drove 0.3 m/s, the
    # policy's dead reckoning 0.09 m/s)
    assert [f.n_points for f in dead.frames] == [f.n_points for f in rec.frames]
    assert [f.obstacles for f in dead.frames] == [f.obstacles for f in rec.frames]
    assert abs(dead.final_pose[0] - rec.final_pose[0]) > 0.1
    assert not np.array_equal(dead.points_world, rec.points_world)


def test_a_frame_without_a_recorded_pose_is_refused(tmp_path):
    few = Poses(frame=POSES.frame[:5], t=POSES.t[:5], x=POSES.x[:5], y=POSES.y[:5],
                theta=POSES.theta[:5])
    with pytest.raises(PoseFileError, match=r"odo: no pose for input frame 5 \(.*frame_004"):
        replay_sequence(_frames(), RIG, poses=few, poses_source="odo", out_dir=tmp_path / "n")
    assert list((tmp_path / "n").iterdir()) == []


def test_command_comparer_counts_and_figures():
    drive = DriveSpec()
    cmp = CommandComparer(drive=drive, v_tol_mps=0.05, omega_tol_rad_s=0.1)
    b, s = drive.wheel_radius_m, drive.half_axle_m
    # straight at 2 rad/s: v = 2 b = 0.1 m/s; a turn in place: omega = b (2 - -2) / (2 s)
    rows = [cmp.add(0, "a", 1.0, WheelCommand(2.0, 2.0), 0.1, 0.0),
            cmp.add(1, 'b"c', 1.1, WheelCommand(-2.0, 2.0), 0.0, 0.0),
            cmp.add(2, "d", 1.2, WheelCommand(2.0, 2.0), np.nan, np.nan),
            cmp.add(3, "e", 1.3, WheelCommand(2.0, 2.0), 0.13, 0.0)]
    w = 2 * b / s
    assert rows[0] == '0,"a",1.000000,0.100000,0.000000,0.100000,0.000000,0.000000,0.000000,0\n'
    assert rows[1].startswith("1,\"b'c\",") and rows[1].endswith(",1\n")
    assert rows[2] == '2,"d",1.200000,0.100000,0.000000,,,,,\n'
    got = cmp.summary()
    assert (got.n_frames, got.n_compared, got.n_beyond) == (4, 3, 1)
    assert got.fraction_beyond == pytest.approx(1 / 3)
    assert got.rms_dv_mps == pytest.approx(np.sqrt(0.03**2 / 3))
    assert got.rms_domega_rad_s == pytest.approx(np.sqrt(w**2 / 3))
    assert got.max_abs_domega_rad_s == pytest.approx(w)
    j = got.to_json()
    assert j["frames_without_command"] == 1 and j["fraction_beyond"] == round(1 / 3, 6)
    empty = CommandComparer().summary()
    assert (empty.rms_dv_mps, empty.fraction_beyond) == (None, None)
    with pytest.raises(ConfigError, match="v_tol_mps"):
        CommandComparer(v_tol_mps=0.0)
