"""``lasercal simulate``: its output folder is replaced as a whole (frames of a run included)."""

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
