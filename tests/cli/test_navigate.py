import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from lasercal.cli.navigate import navigate
from lasercal.cli.simulate import simulate

runner = CliRunner()


def make_app() -> typer.Typer:
    app = typer.Typer()
    app.command()(navigate)
    app.command()(simulate)
    return app


def test_simulate_bundled_world_writes_outputs(tmp_path):
    out = tmp_path / "sim"
    res = runner.invoke(make_app(), ["simulate", "paper_fig11", "--sensor", "truth", "-o",
                                     str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["outcome"] == "reached"
    assert "avoid_left" in summary["stages"] and "avoid_right" in summary["stages"]
    for name in ("trajectory.csv", "events.jsonl", "trajectory.png"):
        assert (out / name).stat().st_size > 0
    kinds = [json.loads(x)["kind"] for x in (out / "events.jsonl").read_text().splitlines()]
    assert kinds[0] == "start" and kinds[-1] == "reached"
    assert not list(out.glob(".*tmp*"))                 # atomic writes leave no temp file


def test_simulate_frames_and_a_timeout(tmp_path):
    out = tmp_path / "sim"
    res = runner.invoke(make_app(), ["simulate", "paper_fig11", "-o", str(out), "--frames",
                                     "--frame-every", "2", "--time-limit", "0.2", "--quiet"])
    assert res.exit_code == 0, res.output
    assert res.stdout == ""
    assert len(list((out / "frames").glob("*.png"))) == 3     # 6 frames, every 2nd
    assert (out / "frames.mp4").exists()
    assert json.loads((out / "events.jsonl").read_text().splitlines()[-1])["kind"] == "timeout"


def test_simulate_bad_world_names_the_field_and_line(tmp_path):
    bad = tmp_path / "w.yaml"
    bad.write_text("format_version: 1\ncylinders:\n  - {center: [1.0, 0.0]}\n")
    res = runner.invoke(make_app(), ["simulate", str(bad), "-o", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "w.yaml:3" in res.stderr and "radius" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    res = runner.invoke(make_app(), ["simulate", str(tmp_path / "none.yaml")])
    assert res.exit_code == 2 and "no such world" in res.stderr


def _frames(tmp_path: Path, n: int, blank: bool = False) -> list[str]:
    import cv2

    from lasercal.frames import T_world_robot
    from lasercal.scene import Cylinder, Target, World
    from lasercal.sim.loop import default_sim_rig, scaled_camera
    from lasercal.sim.render import Renderer
    from lasercal.sim.render.config import DEFAULT_RENDER, LaserSpec

    rig = default_sim_rig()
    cam = scaled_camera(rig.camera, 0.5)
    world = World(cylinders=(Cylinder((1.0, 0.1), 0.25),), target=Target((3.0, -0.5)))
    r = Renderer(cam, config=DEFAULT_RENDER.fast())
    names = []
    for i in range(n):
        T = T_world_robot(0.03 * i, 0.0, 0.0) @ rig.mount.T_robot_cam
        img = r.world_view(LaserSpec(plane=rig.laser, power=60.0), world, T, rng=i).image
        if blank:
            img = np.full_like(img, 60)
        p = tmp_path / f"f{i:02d}.png"
        cv2.imwrite(str(p), img[..., ::-1])
        names.append(str(p))
    return names


@pytest.fixture
def rig_file(tmp_path):
    from dataclasses import replace

    from lasercal.io import rigfile
    from lasercal.sim.loop import default_sim_rig, scaled_camera

    rig = default_sim_rig()
    path = tmp_path / "rig.yaml"
    rigfile.save_rig(path, replace(rig, camera=scaled_camera(rig.camera, 0.5)))
    return path


def test_navigate_replays_frames(tmp_path, rig_file):
    frames = _frames(tmp_path, 4)
    out = tmp_path / "nav"
    res = runner.invoke(make_app(), ["navigate", *frames, "--calib", str(rig_file), "-o",
                                     str(out), "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["frames"] == 4
    rows = (out / "commands.csv").read_text().splitlines()
    assert rows[0].startswith("frame,name,t,decision,omega_l,omega_r") and len(rows) == 5
    # a cylinder 0.75 m ahead, mostly left of the centre line: Table 1 turns right
    assert all(",turn_right," in r for r in rows[1:])
    assert (out / "birdseye.png").stat().st_size > 0
    assert len((out / "trajectory.csv").read_text().splitlines()) == 6   # start + 4 steps


def test_navigate_without_stripe_keeps_heading_slowly(tmp_path, rig_file):
    frames = _frames(tmp_path, 3, blank=True)
    out = tmp_path / "nav"
    res = runner.invoke(make_app(), ["navigate", *frames, "--calib", str(rig_file), "-o",
                                     str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    lines = [json.loads(x) for x in (out / "decisions.jsonl").read_text().splitlines()]
    assert [d["decision"] for d in lines] == ["keep_heading"] * 3
    assert all(d["forward_scale"] < 1 and d["omega_l"] == d["omega_r"] for d in lines)


def test_navigate_errors_are_one_line(tmp_path, rig_file):
    res = runner.invoke(make_app(), ["navigate", str(tmp_path / "missing*.png"), "--calib",
                                     str(rig_file), "-o", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert len(res.stderr.strip().splitlines()) == 1
