import math

import pytest

from lasercal.errors import WorldFileError
from lasercal.io.worldfile import dump_world, load_world, loads_world
from lasercal.scene import Cylinder, Target, World


def test_round_trip(tmp_path):
    world = World(cylinders=(Cylinder((1.5, -0.05), 0.25),), target=Target((4.2, 0.3)))
    assert loads_world(dump_world(world)) == world


def test_start_heading_is_degrees_in_the_file_and_rig_is_relative(tmp_path):
    (tmp_path / "w.yaml").write_text("robot: {start: [0, 0, 90]}\nrig: rig.yaml\n")
    w = load_world(tmp_path / "w.yaml")
    assert math.isclose(w.robot.start[2], math.pi / 2)
    assert w.rig == str((tmp_path / "rig.yaml").resolve())


@pytest.mark.parametrize(("text", "match"), [
    ("cylinders:\n  - {center: [1, 2], radius: 0.2}\n  - {center: [1], radius: 0.2}\n",
     r"w.yaml:3: cylinders\[1\]: 'center' expected 2 finite numbers"),
    ("cylinders:\n  - {center: [1, 2]}\n", r"w.yaml:2: cylinders\[0\]: missing field 'radius'"),
    ("boxes:\n  - {center: [1, 2], size: [1, 1, 1], colour: 3}\n",
     r"w.yaml:2: .*unknown field 'colour'"),
    ("robot:\n  footprint_radius_m: -1\n", r"w.yaml:2: robot: 'footprint_radius_m' is -1"),
    ("targte: {position: [1, 2]}\n", r"w.yaml:1: world: unknown field 'targte'"),
    ("walls: {start: [0, 0]}\n", r"w.yaml:1: world: 'walls' expected a list"),
    ("cylinders: [\n", r"w.yaml:2: not valid YAML"),
    ("", "empty"),
])
def test_bad_world_names_field_and_line(tmp_path, text, match):
    (tmp_path / "w.yaml").write_text(text)
    with pytest.raises(WorldFileError, match=match):
        load_world(tmp_path / "w.yaml")
