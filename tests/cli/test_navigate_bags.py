"""navigate on a robot's own recording: recorded poses, its cmd_vel compared, a bag written."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from lasercal.cli.main import app
from lasercal.io.pointcloud import read_points_ply
from lasercal.io.poses import read_poses
from lasercal.nav.kinematics import body_velocity
from tests._paths import CALIB_DATA
from tests.cli._faults import kill_at
from tests.io.test_bag_in import header, odometry_msg, typestore, write_bag
from tests.io.test_bag_out import _read, _stamp_ns

runner = CliRunner()
SEQ = CALIB_DATA / "sequence"
RIG = str(CALIB_DATA / "rig.yaml")
T0_NS = 1_700_000_000 * 10**9
POSES = read_poses(SEQ / "poses.csv")
STAMPS_NS = [T0_NS + round(t * 1e9) for t in POSES.t]


def twist_msg(ts, v, omega, stamp_ns=None):
    """A Twist, or a TwistStamped with ``stamp_ns``."""
    vec = ts.types["geometry_msgs/msg/Vector3"]
    tw = ts.types["geometry_msgs/msg/Twist"](linear=vec(x=v, y=0.0, z=0.0),
                                            angular=vec(x=0.0, y=0.0, z=omega))
    if stamp_ns is None:
        return tw
    return ts.types["geometry_msgs/msg/TwistStamped"](header=header(ts, stamp_ns, "base_link"),
                                                      twist=tw)


def sequence_bag(path, *, cmd_vel=None, stamped=False, kind="mcap_file"):
    """calib_data/sequence as a bag: PNG frames at the pose file's times, its poses as
    odometry at the same times, and ``cmd_vel`` (a list of (v, omega) or None per frame)."""
    ts = typestore(kind)
    msgs = []
    for i, (png, t_ns) in enumerate(zip(sorted(SEQ.glob("frame_*.png")), STAMPS_NS,
                                        strict=True)):
        img = ts.types["sensor_msgs/msg/CompressedImage"](
            header=header(ts, t_ns), format="png",
            data=np.frombuffer(png.read_bytes(), np.uint8))
        msgs.append(("/camera/image/compressed", img, t_ns))
        msgs.append(("/odom", odometry_msg(ts, t_ns, POSES.x[i], POSES.y[i], POSES.theta[i]),
                     t_ns))
        if cmd_vel is not None and cmd_vel[i] is not None:
            msg = twist_msg(ts, *cmd_vel[i], stamp_ns=t_ns if stamped else None)
            msgs.append(("/cmd_vel", msg, t_ns))
    return write_bag(path, kind, msgs)


@pytest.fixture(scope="module")
def policy_run(tmp_path_factory):
    """navigate on the bag with its odometry and no cmd_vel: the policy's commands."""
    d = tmp_path_factory.mktemp("seqbag")
    bag = sequence_bag(d / "run")
    res = runner.invoke(app, ["navigate", str(bag), "--calib", RIG, "-o", str(d / "nav"),
                              "--odom-topic", "/odom", "--json"])
    assert res.exit_code == 0, res.output
    lines = [json.loads(x) for x in (d / "nav" / "decisions.jsonl").read_text().splitlines()]
    v, omega = body_velocity([x["omega_l"] for x in lines], [x["omega_r"] for x in lines])
    return {"dir": d, "bag": bag, "summary": json.loads(res.stdout), "decisions": lines,
            "v": v, "omega": omega}


def test_recorded_poses_place_the_memory_instead_of_dead_reckoning(policy_run, tmp_path):
    summary = policy_run["summary"]
    assert summary["frames"] == 30 and summary["poses"].endswith(" /odom")
    assert summary["cmd_vel"] is None  # the bag has none
    # the trajectory is the recorded one: a row per frame, the odometry's pose
    rows = np.loadtxt(policy_run["dir"] / "nav" / "trajectory.csv", delimiter=",", skiprows=1)
    assert rows.shape == (30, 4) and rows[:, 0].tolist() == list(range(30))
    np.testing.assert_allclose(rows[:, 1:], np.column_stack([POSES.x, POSES.y, POSES.theta]),
                               atol=1e-5)
    # the same frames from PNG files with the pose file: the same run, frame for frame
    res = runner.invoke(app, ["navigate", str(SEQ), "--calib", RIG, "-o", str(tmp_path / "png"),
                              "--poses", str(SEQ / "poses.csv"), "--json"])
    assert res.exit_code == 0, res.output
    png = [json.loads(x) for x in (tmp_path / "png" / "decisions.jsonl").read_text()
           .splitlines()]
    drop = ("name", "frame", "omega_l", "omega_r")
    assert [{k: v for k, v in x.items() if k not in drop} for x in png] == [
        {k: v for k, v in x.items() if k not in drop} for x in policy_run["decisions"]]
    # the wheel speeds to rounding: the odometry's quaternion round trip moves a heading by 1e-16
    for key in ("omega_l", "omega_r"):
        np.testing.assert_allclose([x[key] for x in png],
                                   [x[key] for x in policy_run["decisions"]], atol=1e-9)
    # and not the dead-reckoned run: its path is the policy's slow straight line
    res = runner.invoke(app, ["navigate", str(SEQ), "--calib", RIG, "-o", str(tmp_path / "dr"),
                              "--json"])
    dead = json.loads(res.stdout)
    assert dead["poses"] == "dead reckoning"
    assert abs(dead["final_pose"][0] - POSES.x[-1]) > 0.3
    assert json.loads(res.stdout)["final_pose"] != summary["final_pose"]


def test_commands_equal_to_the_recorded_ones_differ_nowhere_but_where_changed(policy_run,
                                                                           tmp_path):
    cmds = [(float(v), float(w)) for v, w in zip(policy_run["v"], policy_run["omega"],
                                                 strict=True)]
    cmds[5] = (cmds[5][0] + 0.2, cmds[5][1])           # the robot drove faster at frame 5
    cmds[:3] = [None] * 3                                # and had no command before frame 3
    bag = sequence_bag(tmp_path / "run", cmd_vel=cmds)
    out = tmp_path / "nav"
    res = runner.invoke(app, ["navigate", str(bag), "--calib", RIG, "-o", str(out),
                              "--odom-topic", "/odom", "--json"])
    assert res.exit_code == 0, res.output
    c = json.loads(res.stdout)["cmd_vel"]
    assert c["topic"] == "/cmd_vel" and c["file"] == "cmd_vel_compare.csv"  # the only Twist topic
    assert (c["frames"], c["frames_compared"], c["frames_without_command"]) == (30, 27, 3)
    assert (c["frames_beyond"], c["fraction_beyond"]) == (1, round(1 / 27, 6))
    assert c["max_abs_dv_mps"] == pytest.approx(0.2, abs=1e-6)
    assert c["rms_dv_mps"] == pytest.approx(0.2 / np.sqrt(27), abs=1e-6)
    assert c["rms_domega_rad_s"] == pytest.approx(0.0, abs=1e-9)
    table = (out / "cmd_vel_compare.csv").read_text().splitlines()
    assert table[0] == "frame,name,t,v,omega,v_recorded,omega_recorded,dv,domega,beyond"
    cols = [r.split(",") for r in table[1:]]
    assert [r[-1] for r in cols] == [""] * 3 + ["0", "0", "1"] + ["0"] * 24
    assert [float(r[2]) for r in cols] == pytest.approx([t * 1e-9 for t in STAMPS_NS], abs=1e-5)
    assert float(cols[5][7]) == pytest.approx(-0.2, abs=1e-6)    # dv = policy - recorded
    # the printed summary says the same in one line
    res = runner.invoke(app, ["navigate", str(bag), "--calib", RIG, "-o", str(out),
                              "--odom-topic", "/odom", "--cmd-tol-v", "0.3"])
    assert res.exit_code == 0, res.output
    line, = [x for x in res.stdout.splitlines() if x.startswith("commands vs /cmd_vel")]
    assert "over 27 of 30 frames" in line and "0.0 % beyond 0.3 m/s" in line


def test_twist_stamped_uses_its_stamp_and_a_stale_command_is_none(policy_run, tmp_path):
    # TwistStamped stamped at the frame time but logged 0.6 s late: the stamp is its time
    cmds = [(float(v), float(w)) for v, w in zip(policy_run["v"], policy_run["omega"],
                                                 strict=True)]
    bag = sequence_bag(tmp_path / "run", cmd_vel=cmds, stamped=True)
    res = runner.invoke(app, ["navigate", str(bag), "--calib", RIG, "-o", str(tmp_path / "n"),
                              "--odom-topic", "/odom", "--cmd-vel-topic", "/cmd_vel", "--json"])
    assert res.exit_code == 0, res.output
    c = json.loads(res.stdout)["cmd_vel"]
    assert (c["frames_compared"], c["frames_beyond"], c["max_abs_dv_mps"]) == (30, 0, 0.0)
    # one command at the start only: it is stale (over 0.5 s old) from frame 6 on
    bag = sequence_bag(tmp_path / "one", cmd_vel=[cmds[0]] + [None] * 29)
    res = runner.invoke(app, ["navigate", str(bag), "--calib", RIG, "-o", str(tmp_path / "o"),
                              "--odom-topic", "/odom", "--json"])
    assert json.loads(res.stdout)["cmd_vel"]["frames_compared"] == 6


def test_cmd_vel_and_pose_errors_are_one_line(policy_run, tmp_path):
    bag, rig = str(policy_run["bag"]), RIG
    for args, message in (
            ([bag, "--cmd-vel-topic", "/odom"], "/odom: it is nav_msgs/msg/Odometry, expected "
                                                "geometry_msgs/Twist"),
            ([str(SEQ), "--cmd-vel-topic", "/cmd_vel"], "the input is not a ROS bag"),
            ([bag, "--odom-topic", "/odom", "--poses", str(SEQ / "poses.csv")],
             "give one source of poses")):
        res = runner.invoke(app, ["navigate", *args, "--calib", rig, "-o", str(tmp_path / "x")])
        assert res.exit_code == 2, res.output
        line, = res.stderr.strip().splitlines()
        assert message in line
        assert not (tmp_path / "x").exists()
    # a pose file without a pose for a frame that is replayed
    short = tmp_path / "short.csv"
    short.write_text("\n".join((SEQ / "poses.csv").read_text().splitlines()[:11]) + "\n")
    res = runner.invoke(app, ["navigate", str(SEQ), "--calib", rig, "-o", str(tmp_path / "x"),
                              "--poses", str(short)])
    assert res.exit_code == 2
    line, = res.stderr.strip().splitlines()
    assert "short.csv: no pose for input frame 10" in line and not (tmp_path / "x").exists()


# ---- navigate --bag-out ----------------------------------------------------------------------

def test_navigate_writes_a_bag_with_its_commands_and_decisions(policy_run, tmp_path):
    out_bag = tmp_path / "bags" / "nav.mcap"
    out_bag.parent.mkdir()
    out = tmp_path / "nav"
    res = runner.invoke(app, ["navigate", str(policy_run["bag"]), "--calib", RIG, "-o",
                              str(out), "--odom-topic", "/odom", "--bag-out", str(out_bag),
                              "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["bag_out"] == str(out_bag)
    msgs, types = _read(out_bag)
    assert {k: len(v) for k, v in msgs.items()} == {
        "/tf_static": 1, "/lasercal/points": 30, "/lasercal/scan": 30, "/tf": 30,
        "/cmd_vel": 30, "/lasercal/decisions": 30, "/lasercal/map": 1}
    assert types == {"/tf_static": "tf2_msgs/msg/TFMessage", "/tf": "tf2_msgs/msg/TFMessage",
                     "/lasercal/points": "sensor_msgs/msg/PointCloud2",
                     "/lasercal/scan": "sensor_msgs/msg/LaserScan",
                     "/cmd_vel": "geometry_msgs/msg/Twist",
                     "/lasercal/decisions": "std_msgs/msg/String",
                     "/lasercal/map": "nav_msgs/msg/OccupancyGrid"}
    # stamped with the input bag's times: header stamps and log times alike
    for topic in ("/lasercal/points", "/lasercal/scan", "/cmd_vel", "/lasercal/decisions", "/tf"):
        assert [t for t, _ in msgs[topic]] == STAMPS_NS, topic
    assert [_stamp_ns(m.header) for _, m in msgs["/lasercal/points"]] == STAMPS_NS
    assert msgs["/lasercal/map"][0][0] == STAMPS_NS[-1]
    # frame ids: poses from odometry are in REP-105's odom frame
    assert {m.header.frame_id for _, m in msgs["/lasercal/points"]} == {"camera_optical"}
    assert {m.header.frame_id for _, m in msgs["/lasercal/scan"]} == {"base_link"}
    tf = [m.transforms[0] for _, m in msgs["/tf"]]
    assert {(x.header.frame_id, x.child_frame_id) for x in tf} == {("odom", "base_link")}
    np.testing.assert_allclose([x.transform.translation.x for x in tf], POSES.x, atol=1e-9)
    assert msgs["/lasercal/map"][0][1].header.frame_id == "odom"
    static = msgs["/tf_static"][0][1].transforms[0]
    assert (static.header.frame_id, static.child_frame_id) == ("base_link", "camera_optical")
    # the Twist is the policy's command, the String its decisions.jsonl decision
    twists = [m for _, m in msgs["/cmd_vel"]]
    np.testing.assert_allclose([m.linear.x for m in twists], policy_run["v"], atol=1e-12)
    np.testing.assert_allclose([m.angular.z for m in twists], policy_run["omega"], atol=1e-12)
    decisions = [json.loads(m.data) for _, m in msgs["/lasercal/decisions"]]
    assert [d["frame"] for d in decisions] == list(range(30))
    for d, line in zip(decisions, policy_run["decisions"], strict=True):
        assert {k: line[k] for k in d} == d
    # the points are points.ply's, frame by frame
    ply = read_points_ply(out / "points.ply")
    for i, (_, m) in enumerate(msgs["/lasercal/points"]):
        table = np.frombuffer(bytes(m.data), "<f4").reshape(-1, 6)
        mine = ply[ply["frame"] == i]
        want = np.column_stack([mine["x"], mine["y"], mine["z"], mine["u"], mine["v"]])
        np.testing.assert_array_equal(table[:, [0, 1, 2, 4, 5]], want.astype(np.float32))
    assert sorted(p.name for p in out_bag.parent.iterdir()) == ["nav.mcap"]


def test_an_interrupted_navigate_leaves_no_bag(policy_run, tmp_path, monkeypatch):
    out_bag = tmp_path / "nav.mcap"
    kill_at(monkeypatch, "lasercal.io.bag_out.NavRecorder.__call__", call=3)
    res = runner.invoke(app, ["navigate", str(policy_run["bag"]), "--calib", RIG, "-o",
                              str(tmp_path / "nav"), "--bag-out", str(out_bag)])
    assert res.exit_code == 130 and res.stderr.strip() == "error: interrupted"
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.parametrize("every", [1, 2])
def test_a_bag_without_odometry_dead_reckons_over_its_frames_stamps(policy_run, tmp_path, every):
    # the sequence is 10 Hz: the bag's stamps say so, the PNG files need --fps 10
    def final(args, name):
        res = runner.invoke(app, ["navigate", *args, "--calib", RIG, "-o", str(tmp_path / name),
                                  "--every", str(every), "--json"])
        assert res.exit_code == 0, res.output
        summary = json.loads(res.stdout)
        assert summary["poses"] == "dead reckoning"
        return np.array(summary["final_pose"]), tmp_path / name

    bag, bag_dir = final([str(policy_run["bag"])], "bag")
    png, _ = final([str(SEQ), "--fps", "10"], "png")
    at_30_hz, _ = final([str(SEQ)], "png30")
    np.testing.assert_allclose(bag, png, atol=1e-6)
    assert np.hypot(*(bag - at_30_hz)[:2]) > 0.05    # three times the path: not 1/30 s a frame
    rows = (bag_dir / "commands.csv").read_text().splitlines()[1:]
    t = [float(r.split(",")[2]) for r in rows]
    np.testing.assert_allclose(t, POSES.t[::every][:len(t)] - POSES.t[0], atol=1e-6)
