"""``lasercal world import`` and ``generate`` through the CLI: files written, options checked."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from lasercal.cli.main import app
from lasercal.io.worldfile import load_world
from tests._paths import SHARED_DATA

runner = CliRunner()
BARN = SHARED_DATA / "barn_sample"
SDF = """<sdf version='1.6'><world name='w'>
<model name='ground_plane'><static>1</static><link name='l'><collision name='c'><geometry>
<plane><normal>0 0 1</normal></plane></geometry></collision></link></model>
<model name='post'><static>1</static><pose>2 0.5 0 0 0 0</pose><link name='l'>
<collision name='c'><geometry><cylinder><radius>0.1</radius><length>1</length></cylinder>
</geometry></collision></link></model>
<model name='duck'><static>1</static><link name='l'><visual name='v'><geometry><mesh>
<uri>duck.dae</uri></mesh></geometry></visual></link></model>
</world></sdf>"""


@pytest.fixture
def sdf(tmp_path):
    path = tmp_path / "w.world"
    path.write_text(SDF)
    return path


def test_import_writes_a_world_with_start_goal_and_robot(tmp_path, sdf):
    out = tmp_path / "w.yaml"
    res = runner.invoke(app, ["world", "import", str(sdf), "-o", str(out), "--start=-1,0,1.5",
                              "--goal", "3,0.5", "--robot", "jackal", "--json"])
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    assert summary["cylinders"] == 1 and summary["skipped"] == ["duck/l/v (mesh geometry)"]
    assert "warning:" not in res.stderr  # --json: the warning is in the summary, not on stderr
    assert summary["warnings"] and "duck" in summary["warnings"][0]
    world = load_world(out)
    assert world.cylinders[0].center == (2.0, 0.5) and world.target.position == (3.0, 0.5)
    assert world.robot.start == pytest.approx((-1.0, 0.0, 1.5))
    assert world.robot.width_m == 0.43 and world.robot.footprint_radius_m == pytest.approx(
        np.hypot(0.43, 0.508) / 2)
    assert sorted(tmp_path.iterdir()) == sorted([sdf, out])  # no temporary file left


def test_import_prints_one_warning_line_for_the_skipped(tmp_path, sdf):
    res = runner.invoke(app, ["world", "import", str(sdf), "-o", str(tmp_path / "w.yaml"),
                              "--robot-width", "0.5", "--robot-length", "0.6"])
    assert res.exit_code == 0, res.output
    warned = [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")]
    assert len(warned) == 1 and "duck/l/v (mesh geometry)" in warned[0]
    assert "1 cylinders" in res.stdout
    robot = load_world(tmp_path / "w.yaml").robot
    assert robot.width_m == 0.5
    assert robot.footprint_radius_m == pytest.approx(np.hypot(0.5, 0.6) / 2)


@pytest.mark.parametrize(("args", "text"), [
    (["--start", "1,2"], "--start: '1,2', expected 3 comma-separated numbers"),
    (["--goal", "a,b"], "--goal: 'a,b', expected 2"),
    (["--robot", "jackal", "--robot-width", "0.4"], "a preset or --robot-width"),
    (["--robot", "tank"], "unknown preset 'tank' (known: jackal)"),
    (["--robot-width", "0.4"], "go together"),
    (["--path-cells", "0.15,0,0"], "give the reference path with --path"),
])
def test_bad_options_are_one_line_errors(tmp_path, sdf, args, text):
    out = tmp_path / "w.yaml"
    res = runner.invoke(app, ["world", "import", str(sdf), "-o", str(out), *args])
    assert res.exit_code == 2 and text in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_a_file_that_is_not_sdf_is_refused(tmp_path):
    bad = tmp_path / "w.world"
    bad.write_text("<robot/>")
    res = runner.invoke(app, ["world", "import", str(bad), "-o", str(tmp_path / "o.yaml")])
    assert res.exit_code == 2 and "expected <sdf>" in res.stderr


@pytest.mark.skipif(not BARN.is_dir(), reason="shared BARN sample absent")
def test_barn_world_with_its_reference_path(tmp_path):
    out = tmp_path / "world_5.yaml"
    res = runner.invoke(app, ["world", "import", str(BARN / "world_5.world"), "-o", str(out),
                              "--start=-2.25,3,1.5708", "--goal=-2.25,13", "--robot", "jackal",
                              "--path", str(BARN / "path_5.npy"),
                              "--path-cells=0.15,-4.575,5.075", "-q"])
    assert res.exit_code == 0, res.output
    assert res.stdout == "" and res.stderr == ""
    world = load_world(out)
    assert len(world.cylinders) == 187 and len(world.reference_path) == 34
    assert world.reference_path[-1] == (-1.275, 9.425)


def test_generate_writes_seeded_worlds_the_library_makes(tmp_path):
    from lasercal.sim.random_worlds import barn_like_world, random_world

    out = tmp_path / "barn"
    res = runner.invoke(app, ["world", "generate", str(out), "--count", "3", "--seed", "2",
                              "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["seeds"] == [2000, 2002]
    files = sorted(out.glob("*.yaml"))
    assert [f.name for f in files] == ["world_2000.yaml", "world_2001.yaml", "world_2002.yaml"]
    world = load_world(files[2])
    assert world == barn_like_world(2002) and len(world.reference_path) > 10
    res = runner.invoke(app, ["world", "generate", str(tmp_path / "rnd"), "--kind", "random",
                              "--count", "1", "-q"])
    assert res.exit_code == 0 and res.stdout == ""
    assert load_world(tmp_path / "rnd" / "world_0000.yaml") == random_world(0)


def test_generate_refuses_a_folder_it_did_not_write(tmp_path):
    (tmp_path / "mine.txt").write_text("keep me")
    res = runner.invoke(app, ["world", "generate", str(tmp_path), "--count", "1"])
    assert res.exit_code == 2 and (tmp_path / "mine.txt").read_text() == "keep me"
    assert not list(tmp_path.glob("world_*.yaml"))
