"""``lasercal simulate`` through the CLI: outputs, errors, and its folder replaced as a whole."""

import json

from typer.testing import CliRunner

from lasercal.cli.main import app
from lasercal.io.outdir import MANIFEST_NAME
from tests.cli._faults import folder_files, kill_at, siblings

runner = CliRunner()
FAST = ["simulate", "paper_fig11", "--sensor", "truth", "--time-limit", "0.3", "-q"]


def test_frames_of_an_earlier_run_are_gone_after_a_rerun(tmp_path):
    out = tmp_path / "sim"
    # the truth sensor renders no frame: the image pipeline, for a few steps
    res = runner.invoke(app, ["simulate", "paper_fig11", "--time-limit", "0.2", "-q", "-o",
                              str(out), "--frames", "--frame-every", "2"])
    assert res.exit_code == 0, res.output
    assert (out / "frames.mp4").is_file() and list((out / "frames").glob("*.png"))
    res = runner.invoke(app, [*FAST, "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert sorted(folder_files(out)) == [MANIFEST_NAME, "events.jsonl", "trajectory.csv",
                                         "trajectory.png"]
    assert json.loads((out / MANIFEST_NAME).read_text())["command"] == "simulate"


def test_interrupted_plot_leaves_the_earlier_run(tmp_path, monkeypatch):
    out = tmp_path / "sim"
    assert runner.invoke(app, [*FAST, "-o", str(out)]).exit_code == 0
    before = folder_files(out)
    kill = kill_at(monkeypatch, "lasercal.plots.nav.plot_sim")
    res = runner.invoke(app, [*FAST, "-o", str(out), "--seed", "3"])
    assert res.exit_code == 130 and res.stderr.strip() == "error: interrupted"
    assert kill.new is None and folder_files(out) == before and siblings(out) == []


def test_a_foreign_folder_is_refused_without_force(tmp_path):
    out = tmp_path / "sim"
    out.mkdir()
    (out / "data.csv").write_text("1,2\n")
    res = runner.invoke(app, [*FAST, "-o", str(out)])
    assert res.exit_code == 2 and "lasercal did not write it" in res.stderr
    assert folder_files(out) == {"data.csv": b"1,2\n"}
    assert runner.invoke(app, [*FAST, "-o", str(out), "--force"]).exit_code == 0
    assert not (out / "data.csv").exists() and (out / "trajectory.csv").is_file()


def test_simulate_bundled_world_writes_outputs(tmp_path):
    out = tmp_path / "sim"
    res = runner.invoke(app, ["simulate", "paper_fig11", "--sensor", "truth", "-o",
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
    res = runner.invoke(app, ["simulate", "paper_fig11", "-o", str(out), "--frames",
                                     "--frame-every", "2", "--time-limit", "0.2", "--quiet"])
    assert res.exit_code == 0, res.output
    assert res.stdout == ""
    assert len(list((out / "frames").glob("*.png"))) == 3     # 6 frames, every 2nd
    assert (out / "frames.mp4").exists()
    assert json.loads((out / "events.jsonl").read_text().splitlines()[-1])["kind"] == "timeout"


def test_simulate_bad_world_names_the_field_and_line(tmp_path):
    bad = tmp_path / "w.yaml"
    bad.write_text("format_version: 1\ncylinders:\n  - {center: [1.0, 0.0]}\n")
    res = runner.invoke(app, ["simulate", str(bad), "-o", str(tmp_path / "o")])
    assert res.exit_code == 2
    assert "w.yaml:3" in res.stderr and "radius" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    res = runner.invoke(app, ["simulate", str(tmp_path / "none.yaml")])
    assert res.exit_code == 2 and "no such world" in res.stderr
