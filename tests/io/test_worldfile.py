import math

import pytest
from typer.testing import CliRunner

from lasercal.cli.main import app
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


def _cylinders(n: int) -> str:
    return "cylinders:\n" + "".join(f"  - {{center: [{i * 0.01:.2f}, 1.5], radius: 0.25}}\n"
                                    for i in range(n))


def test_ten_thousand_cylinders_parse_with_their_lines(tmp_path):
    # the timing (linear in size: 10,000 and 100,000) is measured by benchmarks/bench_hostile.py
    (tmp_path / "w.yaml").write_text(_cylinders(10_000))
    w = load_world(tmp_path / "w.yaml")
    assert len(w.cylinders) == 10_000 and w.cylinders[9999].center == (99.99, 1.5)
    (tmp_path / "w.yaml").write_text(_cylinders(10_000) + "  - {center: [1], radius: 0.2}\n")
    with pytest.raises(WorldFileError, match=r"w\.yaml:10002: cylinders\[10000\]: 'center'"):
        load_world(tmp_path / "w.yaml")


@pytest.mark.parametrize(("text", "match"), [
    ("a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
     "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\ncylinders: [*c, *c]\n",
     r"w\.yaml:1: anchors and aliases are not allowed \('&a'\)"),
    ("cylinders: &c [*c]\n", r"w\.yaml:1: anchors and aliases are not allowed \('&c'\)"),
    ("floor: {albedo: 0.3}\ncylinders:\n  - &one {center: [1, 2], radius: 0.2}\n  - *one\n",
     r"w\.yaml:3: anchors and aliases are not allowed \('&one'\)"),
    ("cylinders:\n" + "  " + "[" * 40 + "]" * 40 + "\n", r"w\.yaml:2: nesting deeper than 32"),
    ("robot: {start: !!python/tuple [0, 0, 0]}\n", r"w\.yaml:1: the tag .* is not allowed"),
])
def test_hostile_worlds_are_refused_in_one_line(tmp_path, text, match):
    (tmp_path / "w.yaml").write_text(text)
    with pytest.raises(WorldFileError, match=match) as info:
        load_world(tmp_path / "w.yaml")
    assert "\n" not in str(info.value)


def test_numbers_keep_their_yaml_types(tmp_path):
    # scalars are constructed directly (no re-serialising): 1 stays int, "1" stays a string
    (tmp_path / "w.yaml").write_text("cylinders:\n  - {center: [1, 2], radius: '0.2'}\n")
    with pytest.raises(WorldFileError, match=r"w\.yaml:2: .*'radius' is '0\.2', expected"):
        load_world(tmp_path / "w.yaml")
    (tmp_path / "w.yaml").write_text("cylinders:\n  - {center: [1, 2.0], radius: .5}\n")
    assert load_world(tmp_path / "w.yaml").cylinders[0] == Cylinder((1.0, 2.0), 0.5)


def test_cli_refuses_an_alias_world_in_one_line(tmp_path):
    (tmp_path / "w.yaml").write_text("cylinders: &c [*c]\n")
    res = CliRunner().invoke(app, ["simulate", str(tmp_path / "w.yaml"), "-o",
                                   str(tmp_path / "sim")])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "anchors and aliases are not allowed" in lines[0]


@pytest.mark.parametrize("value", ["inf", "nan", "1e9"])
def test_cli_bounds_the_simulated_time(tmp_path, value):
    res = CliRunner().invoke(app, ["simulate", "paper_fig11", "--time-limit", value, "-o",
                                   str(tmp_path / "sim")])
    assert res.exit_code == 2 and "less than or equal to 3600" in res.stderr
    assert not (tmp_path / "sim").exists()
