import numpy as np
import pytest

from lasercal.errors import PoseFileError
from lasercal.io.poses import Poses, read_poses, write_poses


def test_round_trip(tmp_path):
    p = Poses(frame=np.arange(3), t=np.array([0, 1 / 30, 2 / 30]), x=np.array([0, 0.01, 0.02]),
              y=np.zeros(3), theta=np.array([0, 0.001, -0.002]))
    write_poses(tmp_path / "poses.csv", p)
    assert (tmp_path / "poses.csv").read_text().startswith("frame,t,x,y,theta\n")
    back = read_poses(tmp_path / "poses.csv")
    assert np.array_equal(back.frame, p.frame) and np.allclose(back.x, p.x, atol=1e-6)
    assert back.at(2) == pytest.approx((0.02, 0.0, -0.002))


@pytest.mark.parametrize(("text", "match"), [
    ("f,t,x\n", ":1: expected the header"),
    ("frame,t,x,y,theta\n0,0,0,0\n", ":2: expected 5 numbers"),
    ("frame,t,x,y,theta\n0.5,0,0,0,0\n", ":2: frame must be an integer"),
])
def test_bad_pose_file(tmp_path, text, match):
    (tmp_path / "p.csv").write_text(text)
    with pytest.raises(PoseFileError, match=match):
        read_poses(tmp_path / "p.csv")
