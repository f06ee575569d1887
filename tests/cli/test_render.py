"""``lasercal render``: the data set folder is replaced as a whole, with the library's bytes."""

from typer.testing import CliRunner

from lasercal.cli.main import app
from lasercal.io.outdir import MANIFEST_NAME
from lasercal.sim.datasets import render_dataset
from tests.cli._faults import folder_files, kill_at, siblings
from tests.sim.test_datasets import TINY, _write_spec

runner = CliRunner()


def test_cli_writes_the_library_s_bytes_plus_a_manifest(tmp_path):
    spec = _write_spec(tmp_path, TINY)
    render_dataset(spec, tmp_path / "lib")
    res = runner.invoke(app, ["render", str(spec), "-o", str(tmp_path / "cli"), "-q"])
    assert res.exit_code == 0, res.output
    cli = folder_files(tmp_path / "cli")
    assert cli.pop(MANIFEST_NAME) and cli == folder_files(tmp_path / "lib")
    # a rerun into the same folder: the same bytes (rendering is seeded)
    res = runner.invoke(app, ["render", str(spec), "-o", str(tmp_path / "cli"), "-q"])
    again = folder_files(tmp_path / "cli")
    assert res.exit_code == 0 and again.pop(MANIFEST_NAME) and again == cli


def test_rendering_into_the_spec_s_folder_keeps_the_spec(tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    spec = _write_spec(data, TINY)
    text = spec.read_bytes()
    for _ in range(2):                        # a folder holding only the spec is not foreign
        res = runner.invoke(app, ["render", str(spec), "-o", str(data), "-q"])
        assert res.exit_code == 0, res.output
        assert spec.read_bytes() == text and (data / "sequence" / "frame_000.png").is_file()


def test_interrupted_render_leaves_the_earlier_data_set(tmp_path, monkeypatch):
    spec = _write_spec(tmp_path, TINY)
    out = tmp_path / "out"
    assert runner.invoke(app, ["render", str(spec), "-o", str(out), "-q"]).exit_code == 0
    before = folder_files(out)
    _write_spec(tmp_path, {**TINY, "seed": 8})
    kill_at(monkeypatch, "lasercal.sim.datasets._write_png", call=2)
    res = runner.invoke(app, ["render", str(spec), "-o", str(out), "-q"])
    assert res.exit_code == 130 and res.stderr.strip() == "error: interrupted"
    assert folder_files(out) == before and siblings(out) == []
