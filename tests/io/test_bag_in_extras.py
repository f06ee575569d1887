"""bag_in: cmd_vel, the camera_info beside an image topic, laser-off twins by stamp."""

import numpy as np
import pytest

from lasercal.errors import ConfigError, InputImageError, LasercalWarning, PoseFileError
from lasercal.io.bag_in import (
    BagFrame,
    TopicInfo,
    Twists,
    bag_topics,
    choose_camera_info_topic,
    choose_twist_topic,
    frame_period,
    pair_by_stamp,
    read_twists,
    twist_at,
)
from tests.io.test_bag_in import T0_NS, header, typestore, write_bag

TWIST, STAMPED = "geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped"
INFO = "sensor_msgs/msg/CameraInfo"


def _twist(ts, v, w, stamp_ns=None):
    vec = ts.types["geometry_msgs/msg/Vector3"]
    tw = ts.types[TWIST](linear=vec(x=v, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=w))
    return tw if stamp_ns is None else ts.types[STAMPED](header=header(ts, stamp_ns), twist=tw)


@pytest.mark.parametrize("kind", ["ros1", "mcap"])
def test_read_twists_times_by_stamp_or_log_time(tmp_path, kind):
    ts = typestore(kind)
    msgs = [("/cmd_vel", _twist(ts, 0.1 * i, -0.2 * i), T0_NS + i * 10**8) for i in range(3)]
    # stamped 1 s before it was logged: the stamp is its time; logged out of order: sorted
    msgs += [("/stamped", _twist(ts, 0.5, 0.0, T0_NS + 2 * 10**9), T0_NS + 3 * 10**9),
             ("/stamped", _twist(ts, 0.4, 0.0, T0_NS + 10**9), T0_NS + 3 * 10**9 + 1)]
    bag = write_bag(tmp_path / "b", kind, msgs)
    tw = read_twists(bag, "/cmd_vel")
    np.testing.assert_allclose(tw.t, [1.7e9, 1.7e9 + 0.1, 1.7e9 + 0.2], rtol=0, atol=1e-6)
    np.testing.assert_allclose(tw.v, [0.0, 0.1, 0.2])
    np.testing.assert_allclose(tw.omega, [0.0, -0.2, -0.4])
    st = read_twists(bag, "/stamped")
    np.testing.assert_allclose(st.t - 1.7e9, [1.0, 2.0], atol=1e-6)
    assert st.v.tolist() == [0.4, 0.5]
    with pytest.raises(InputImageError, match="no topic /nope; its topics: /cmd_vel, /stamped"):
        read_twists(bag, "/nope")
    topics = bag_topics(bag)
    assert choose_twist_topic(topics, None, bag=bag) == "/cmd_vel"   # the one named so
    assert choose_twist_topic(topics, "/stamped", bag=bag) == "/stamped"


def test_a_twist_topic_without_messages_or_with_nan_is_refused(tmp_path):
    ts = typestore("mcap")
    bag = write_bag(tmp_path / "b", "mcap", [("/c", _twist(ts, np.nan, 0.0), T0_NS)])
    with pytest.raises(PoseFileError, match="not finite"):
        read_twists(bag, "/c")


def test_choosing_the_twist_topic():
    one = [TopicInfo("/base/cmd", TWIST, 3), TopicInfo("/cam", "sensor_msgs/msg/Image", 3)]
    assert choose_twist_topic(one, None) == "/base/cmd"
    assert choose_twist_topic(one[1:], None) is None
    two = [TopicInfo("/a/cmd", TWIST, 3), TopicInfo("/b/cmd", STAMPED, 3)]
    with pytest.warns(LasercalWarning, match=r"several Twist topics \(/a/cmd, /b/cmd\)"):
        assert choose_twist_topic(two, None) is None
    with pytest.raises(InputImageError, match="/cam: it is sensor_msgs/msg/Image"):
        choose_twist_topic(one, "/cam")


def test_twist_at_holds_the_last_command_until_it_is_stale():
    tw = Twists(t=np.array([0.0, 1.0, 1.0]), v=np.array([0.1, 0.2, 0.3]),
                omega=np.array([1.0, 2.0, 3.0]))
    v, w = twist_at([-1e-9, 0.0, 0.5, 0.999, 1.0, 1.5, 1.50001], tw)
    # at 1.0 two commands: the later logged wins; 0.5 s old still holds, older does not
    np.testing.assert_array_equal(v, [np.nan, 0.1, 0.1, np.nan, 0.3, 0.3, np.nan])
    np.testing.assert_array_equal(w, [np.nan, 1.0, 1.0, np.nan, 3.0, 3.0, np.nan])
    v, _ = twist_at([0.999], tw, max_age_s=1.0)
    assert v.tolist() == [0.1]
    with pytest.raises(ConfigError, match="max_age_s"):
        twist_at([0.0], tw, max_age_s=-1.0)


def test_the_camera_info_beside_the_image_topic():
    ts = [TopicInfo("/cam/camera_info", INFO, 1), TopicInfo("/cam/image_raw", "x", 1),
          TopicInfo("/left/camera_info", INFO, 1)]
    assert choose_camera_info_topic(ts, None, "/cam/image_raw") == "/cam/camera_info"
    assert choose_camera_info_topic(ts, None, "/cam/image_raw/compressed") == "/cam/camera_info"
    assert choose_camera_info_topic(ts, None, "/right/image_raw") is None
    assert choose_camera_info_topic(ts, "/left/camera_info", "/cam/image") == "/left/camera_info"
    # two in one namespace: neither is guessed
    two = [*ts, TopicInfo("/cam/camera_info_raw", INFO, 1)]
    assert choose_camera_info_topic(two, None, "/cam/image_raw") is None
    with pytest.raises(InputImageError, match="/cam/image_raw: it is x"):
        choose_camera_info_topic(ts, "/cam/image_raw", "/cam/image_raw")


def _frame(i, t, value=1):
    img = None if value is None else np.full((2, 2, 3), value, np.uint8)
    return BagFrame(f"b#{i:06d}", i, t, t, img, None if img is not None else "bad")


def test_pair_by_stamp_takes_the_nearest_twin_within_the_offset():
    on = [_frame(i, 0.1 * i, 200) for i in range(6)]
    # twins 0.01 s after frames 0, 1, 3 and 0.04 s before frame 4; frame 2's is 0.07 s away
    # (over half a period); frame 5's failed to decode
    off = [_frame(0, 0.01, 10), _frame(1, 0.11, 11), _frame(2, 0.27, 12),
           _frame(3, 0.31, 13), _frame(4, 0.36, 14), _frame(5, 0.5, None)]
    with pytest.warns(LasercalWarning, match=r"2 frame\(s\) have no laser-off twin on /off "
                                             r"within 0.05 s: b#000002, b#000005"):
        got = list(pair_by_stamp(on, off, max_offset_s=0.05, source="/off"))
    assert [f.name for f in got] == [f.name for f in on]
    twins = [None if f.off is None else int(f.off[0, 0, 0]) for f in got]
    assert twins == [10, 11, None, 13, 14, None]
    assert all(np.array_equal(f.image, o.image) for f, o in zip(got, on, strict=True))
    with pytest.raises(ConfigError, match="max_offset_s"):
        pair_by_stamp(on, off, max_offset_s=-1.0)


def test_frame_period():
    assert frame_period([0.0, 0.033, 0.066, 0.2]) == 0.033
    assert frame_period([1.0]) is None and frame_period([1.0, 1.0]) is None
