import json

import numpy as np
import pytest

from lasercal.io.pointcloud import VoxelMap, read_points_ply, write_points_ply
from lasercal.io.rigfile import load_rig
from lasercal.nav.control import WheelCommand
from lasercal.nav.policy import NavDecision
from lasercal.nav.replay import commands_csv, replay_sequence
from lasercal.sensing.reconstruct import FrameInput, iter_frames
from tests._paths import CALIB_DATA

RIG = load_rig(CALIB_DATA / "rig.yaml")


def _frames():
    files = sorted((CALIB_DATA / "sequence").glob("frame_*.png"))
    frames = list(iter_frames(files[:12]))
    return [*frames[:3], FrameInput("gone.png", None, error="gone.png: unreadable"), *frames[3:]]


def test_streamed_replay_writes_what_the_replay_in_memory_holds(tmp_path):
    held = replay_sequence(_frames(), RIG)
    seen = []
    streamed = replay_sequence(_frames(), RIG, out_dir=tmp_path,
                               on_frame=lambda *args: seen.append(args))
    assert (tmp_path / "commands.csv").read_text() == commands_csv(held)
    assert (tmp_path / "trajectory.csv").read_text() == "step,x,y,theta\n" + "".join(
        f"{i},{p[0]:.5f},{p[1]:.5f},{p[2]:.5f}\n" for i, p in enumerate(held.poses))
    lines = [json.dumps({"frame": i, "name": f.name, "n_points": f.n_points,
                         "obstacles": list(f.obstacles), "target_robot": f.target_robot,
                         **f.decision.as_dict(), "omega_l": f.command.omega_l,
                         "omega_r": f.command.omega_r}) for i, f in enumerate(held.frames)]
    assert (tmp_path / "decisions.jsonl").read_text() == "\n".join(lines) + "\n"
    write_points_ply(tmp_path / "held.ply", held.p_cam, held.uv, held.frame, held.sigma_z)
    assert (tmp_path / "points.ply").read_bytes() == (tmp_path / "held.ply").read_bytes()
    assert len(read_points_ply(tmp_path / "points.ply")) > 1000
    # the bounded summary is the held records' summary
    assert streamed.n_frames == held.n_frames == len(held.frames) == 12
    assert streamed.skipped == held.skipped == (("gone.png", "gone.png: unreadable"),)
    counts = {}
    for f in held.frames:
        counts[f.decision.kind.value] = counts.get(f.decision.kind.value, 0) + 1
    assert streamed.decision_counts == counts
    np.testing.assert_array_equal(streamed.path, held.poses)
    np.testing.assert_array_equal(streamed.final_pose, held.poses[-1])
    assert streamed.path_decisions == tuple(f.decision.kind.value for f in held.frames)
    vmap = VoxelMap(0.02)
    vmap.add(np.column_stack([held.points_world, np.zeros(len(held.points_world))]))
    np.testing.assert_array_equal(streamed.obstacle_map, vmap.centroids()[:, :2])
    # the hook: once per replayed frame, with the pose the frame was seen from
    assert [s[0] for s in seen] == list(range(12))
    assert [s[1].name for s in seen] == [f.name for f in held.frames]
    assert all(isinstance(s[3], WheelCommand) and isinstance(s[4], NavDecision) for s in seen)
    assert [s[3] for s in seen] == [f.command for f in held.frames]
    np.testing.assert_array_equal([s[5] for s in seen], held.poses[:-1])
    assert all(s[2].tri.frame == s[0] for s in seen)
    with pytest.raises(ValueError, match="streamed to"):
        _ = streamed.frames


def test_an_interrupted_replay_leaves_no_file(tmp_path):
    def stop(i, *rest):
        if i == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        replay_sequence(_frames(), RIG, out_dir=tmp_path / "nav", on_frame=stop)
    assert list((tmp_path / "nav").iterdir()) == []


def test_a_live_sources_capture_times_set_how_long_each_command_holds():
    frames = [f for f in _frames() if f.image is not None]
    timed = [FrameInput(f.name, f.image, f.off, time_s=100.0 + k / 30) for k, f in
             enumerate(frames)]
    np.testing.assert_allclose(replay_sequence(timed, RIG).poses,
                               replay_sequence(frames, RIG).poses, atol=1e-12)
    # a camera delivering every other frame (the pipeline too slow for the rest): each command
    # holds two periods, as a 15 Hz recording's; counted at 1 / fps the path would be too short
    dropped = timed[::2]
    held = replay_sequence(dropped, RIG, fps=30.0)
    np.testing.assert_allclose(held.poses, replay_sequence(frames[::2], RIG, fps=15.0).poses,
                               atol=1e-12)
    assert [f.t for f in held.frames] == pytest.approx([k * 2 / 30 for k in range(6)])
    naive = replay_sequence(frames[::2], RIG, fps=30.0).poses
    travel = np.hypot(*(held.poses[-1, :2] - held.poses[0, :2]))
    assert travel > 0.05
    assert np.hypot(*(naive[-1, :2] - naive[0, :2])) == pytest.approx(travel / 2, rel=0.05)
