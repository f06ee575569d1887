"""Tests of lasercal.io.yaml_reader: the one bounded, alias-free YAML reading path."""

import time

import numpy as np
import pytest
import yaml

from lasercal.calib.known_distance import load_known_distances
from lasercal.errors import ConfigError, InputImageError, RigFileError, WorldFileError
from lasercal.io.rigfile import load_rig
from lasercal.io.worldfile import load_world
from lasercal.io.yaml_reader import (
    YAML_MAX_BYTES,
    YAML_MAX_DEPTH,
    load_yaml,
    loads_yaml,
    loads_yaml_located,
    read_yaml_text,
)
from lasercal.sim.datasets import load_dataset_spec

ALIAS_BOMB = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{chr(98 + i)}: &{chr(98 + i)} [{', '.join([f'*{chr(97 + i)}'] * 9)}]\n" for i in range(8))


def _loads(text: str):
    return loads_yaml(text, source="f.yaml", error=ConfigError)


def test_plain_data_matches_pyyaml_safe_load():
    text = ("format_version: 1\nname: front\nflag: true\nnothing: null\nm: {rows: 1, data: "
            "[0.5, -2, 1e-3]}\nlist:\n  - 1\n  - two\n3: int key\n")
    assert _loads(text) == yaml.safe_load(text)


def test_located_values_carry_their_lines():
    root = loads_yaml_located("a: 1\nb:\n  - x\n  - {c: 2}\n", source="f.yaml",
                              error=ConfigError)
    assert root is not None and root.line == 1
    b = root.value["b"]
    assert (b.line, b.value[0].line, b.value[1].line, b.value[1].value["c"].line) == (3, 3, 4, 4)
    assert loads_yaml_located("", source="f.yaml", error=ConfigError) is None


@pytest.mark.parametrize(("text", "match"), [
    ("a: 1\nb: &x [1, 2]\nc: *x\n", r"^f\.yaml:2: anchors and aliases are not allowed \('&x'\)"),
    ("a: &a [*a]\n", r"^f\.yaml:1: anchors and aliases are not allowed \('&a'\)"),
    ("a: &lonely 1\n", "anchors and aliases are not allowed"),
    ("a: *undefined\n", r"^f\.yaml:1: anchors and aliases are not allowed \('\*undefined'\)"),
    (ALIAS_BOMB, r"^f\.yaml:1: anchors and aliases are not allowed"),
])
def test_anchors_and_aliases_are_refused_with_the_line(text, match):
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=match):
        _loads(text)
    assert time.perf_counter() - t0 < 0.5   # refused from the events, never expanded


def test_ampersand_and_star_inside_strings_are_fine():
    assert _loads("note: 'R&D *draft*'\nb: \"&x\"\n") == {"note": "R&D *draft*", "b": "&x"}


@pytest.mark.parametrize(("make", "n_huge"), [
    (lambda n: "[" * n + "]" * n, 100_000),       # beyond libyaml's own cap of 1000 as well
    (lambda n: "- " * n + "x\n", 100_000),
    (lambda n: "".join(" " * i + f"k{i}:\n" for i in range(n)) + " " * n + "v\n", 2000),
])
def test_nesting_deeper_than_the_limit_is_refused(make, n_huge):
    with pytest.raises(ConfigError, match=rf"^f\.yaml:\d+: nesting deeper than "
                                          rf"{YAML_MAX_DEPTH} levels"):
        _loads(make(YAML_MAX_DEPTH + 1))
    with pytest.raises(ConfigError, match=r"^f\.yaml:\d+: (nesting deeper|not valid YAML)"):
        _loads(make(n_huge))


def test_nesting_at_the_limit_is_accepted():
    n = YAML_MAX_DEPTH
    value = _loads("[" * n + "1" + "]" * n)
    for _ in range(n):
        value = value[0]
    assert value == 1


def test_documents_over_the_size_limit_are_refused(tmp_path):
    big = "x: '" + "a" * YAML_MAX_BYTES + "'\n"
    with pytest.raises(ConfigError, match=r"^f\.yaml: the YAML document is over 10 MB"):
        _loads(big)
    path = tmp_path / "big.yaml"
    path.write_text(big)
    with pytest.raises(RigFileError, match=r"big\.yaml: the YAML document is over 10 MB"):
        read_yaml_text(path, error=RigFileError, what="rig file")


@pytest.mark.parametrize(("text", "match"), [
    ("a: !!python/object/apply:os.system ['true']\n", r"^f\.yaml:1: the tag .* is not allowed"),
    ("a: !!python/name:os.system ''\n", r"^f\.yaml:1: not valid YAML \(could not determine"),
    ("a: !!set {1, 2}\n", r"^f\.yaml:1: the tag 'tag:yaml.org,2002:set' is not allowed"),
    ("? [1, 2]\n: 3\n", r"^f\.yaml:1: a mapping key must be a plain value"),
    ("a: [1,\n", r"^f\.yaml:2: not valid YAML \(did not find expected node content\)"),
])
def test_unsafe_or_odd_yaml_is_one_line(text, match):
    with pytest.raises(ConfigError, match=match) as info:
        _loads(text)
    assert "\n" not in str(info.value)


def test_bom_is_ignored_and_non_utf8_refused(tmp_path):
    path = tmp_path / "bom.yaml"
    path.write_bytes(b"\xef\xbb\xbfa: 1\n")
    assert load_yaml(path, error=ConfigError, what="file") == {"a": 1}
    path.write_bytes(b"a: \xff\n")
    with pytest.raises(ConfigError, match=r"bom\.yaml: the file is not UTF-8 text \(byte 3\)"):
        load_yaml(path, error=ConfigError, what="file")
    with pytest.raises(ConfigError, match=r"absent\.yaml: cannot read the file"):
        load_yaml(tmp_path / "absent.yaml", error=ConfigError, what="file")


@pytest.mark.parametrize(("loader", "error"), [
    (load_rig, RigFileError), (load_world, WorldFileError), (load_dataset_spec, WorldFileError),
    (load_known_distances, InputImageError)])
def test_every_lasercal_file_goes_through_the_reader(tmp_path, loader, error):
    path = tmp_path / "x.yaml"
    path.write_text("camera_quality: &q {rms_px: 0.1}\nother: *q\n")
    with pytest.raises(error, match=r"x\.yaml:1: anchors and aliases are not allowed"):
        loader(path)
    path.write_text("[" * 40 + "]" * 40)
    with pytest.raises(error, match=r"x\.yaml:1: nesting deeper than"):
        loader(path)


def test_known_distance_file_still_reads(tmp_path):
    path = tmp_path / "kd.yaml"
    path.write_text("points: [[320, 300, 500], [320, 280, 800], [320, 270, 1200]]\n"
                    "baseline_mm: 60\n")
    data = load_known_distances(path)
    assert np.allclose(data.z_m, [0.5, 0.8, 1.2]) and data.baseline_m == pytest.approx(0.06)
