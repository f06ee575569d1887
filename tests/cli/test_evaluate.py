"""``lasercal evaluate`` through the CLI, on an in-process Dask cluster: runs, resume, errors."""

import csv
import json

import pytest
from typer.testing import CliRunner

from lasercal.cli.main import app
from lasercal.io.worldfile import dump_world
from lasercal.sim.loop import PLANNERS
from tests.cli._faults import kill_at
from tests.sim._dask import OPEN, POST, local_cluster

runner = CliRunner()


@pytest.fixture(scope="module")
def scheduler():
    with local_cluster() as cluster:
        yield cluster.scheduler_address


@pytest.fixture
def worlds(tmp_path):
    paths = []
    for name, world in (("open", OPEN), ("post", POST)):
        path = tmp_path / f"{name}.yaml"
        path.write_text(dump_world(world))
        paths.append(str(path))
    return paths


def _args(worlds, out, scheduler, *extra):
    return ["evaluate", *worlds, "--planner", "table1,dwa", "--sensor", "truth", "--seeds", "1",
            "--time-limit", "8", "--frame-scale", "0.25", "--scheduler", scheduler, "-o",
            str(out), *extra]


def _rows(out):
    with (out / "runs.csv").open() as fh:
        return list(csv.DictReader(fh))


def test_evaluate_writes_runs_summary_and_plots_then_resumes(tmp_path, worlds, scheduler):
    out = tmp_path / "ev"
    res = runner.invoke(app, _args(worlds, out, scheduler, "--json"))
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)
    rows = _rows(out)
    assert sorted((r["world"], r["planner"]) for r in rows) == [
        ("open", "dwa"), ("open", "table1"), ("post", "dwa"), ("post", "table1")]
    assert {r["outcome"] for r in rows if r["world"] == "open"} == {"success"}
    assert all(r["barn_metric"] == "" for r in rows if r["world"] == "post")  # no reference
    for p in ("table1", "dwa"):
        s = summary["planners"][p]
        assert s["n"] == 2 and s["counts"] == {"success": 1, "collision": 0, "timeout": 1}
    for name in ("settings.json", "summary.json", "outcomes.png", "time_vs_difficulty.png"):
        assert (out / name).is_file()
    before = (out / "runs.csv").read_text()
    res = runner.invoke(app, _args(worlds, out, scheduler))
    assert res.exit_code == 0, res.output
    assert "4 runs: 4 already in" in res.stdout and "0 to run" in res.stdout
    assert "success" in res.stdout and "Wilson" in res.stdout  # the table, printed
    assert (out / "runs.csv").read_text() == before


def test_an_interrupted_evaluation_keeps_its_finished_runs_and_resumes(tmp_path, worlds,
                                                                       scheduler, monkeypatch):
    out = tmp_path / "ev"
    import lasercal.sim.eval_folder as folder

    real, calls = folder.append_run, []

    def append_then_stop(path, record):
        real(path, record)
        calls.append(record)
        if len(calls) == 1:
            raise KeyboardInterrupt

    monkeypatch.setattr(folder, "append_run", append_then_stop)
    res = runner.invoke(app, _args(worlds, out, scheduler, "-q"))
    assert res.exit_code == 130 and res.stderr.strip() == "error: interrupted"
    assert len(_rows(out)) == 1 and not (out / "summary.json").exists()
    monkeypatch.setattr(folder, "append_run", real)
    res = runner.invoke(app, _args(worlds, out, scheduler))
    assert res.exit_code == 0, res.output
    assert "1 already in" in res.stdout and "3 to run" in res.stdout
    assert len(_rows(out)) == 4 and (out / "summary.json").is_file()


def test_a_rerun_with_other_settings_is_refused(tmp_path, worlds, scheduler):
    out = tmp_path / "ev"
    assert runner.invoke(app, _args(worlds[:1], out, scheduler, "-q", "--planner",
                                    "table1")).exit_code == 0
    res = runner.invoke(app, _args(worlds[:1], out, scheduler, "-q", "--planner", "table1",
                                   "--success-radius", "1"))
    assert res.exit_code == 2 and "success_radius_m = None" in res.stderr
    res = runner.invoke(app, _args(worlds[:1], out, scheduler, "-q", "--planner", "table1",
                                   "--laser-fan", "100"))
    assert res.exit_code == 2 and "laser_fan_deg = 70.0" in res.stderr


@pytest.mark.parametrize(("extra", "text"), [
    (["--planner", "table1,astar"], f"expected distinct names from {', '.join(PLANNERS)}"),
    (["--sensor", "lidar"], "--sensor: expected pipeline or truth"),
    (["--workers", "2"], "--workers: only for the local cluster"),
])
def test_bad_options_are_one_line_errors(tmp_path, worlds, scheduler, extra, text):
    res = runner.invoke(app, _args(worlds, tmp_path / "ev", scheduler, *extra))
    assert res.exit_code == 2 and text in res.stderr, res.output
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "ev").exists()


def test_worlds_it_cannot_run_are_refused_by_name(tmp_path, scheduler):
    gazebo = tmp_path / "w.world"
    gazebo.write_text("<sdf/>")
    no_goal = tmp_path / "empty.yaml"
    no_goal.write_text("format_version: 1\n")
    twin = tmp_path / "sub"
    twin.mkdir()
    (twin / "empty.yaml").write_text("format_version: 1\ntarget: {position: [1, 0]}\n")
    (tmp_path / "other.yaml").write_text("format_version: 1\ntarget: {position: [1, 0]}\n")
    for args, text in (([str(gazebo)], "a Gazebo world; import it first"),
                       ([str(no_goal)], "has no target"),
                       ([str(twin / "empty.yaml"), str(tmp_path / "sub" / ".." / "sub" /
                                                        "empty.yaml")], "also named 'empty'"),
                       (["nowhere.yaml"], "no such world file")):
        res = runner.invoke(app, _args(args, tmp_path / "ev", scheduler))
        assert res.exit_code == 2 and text in res.stderr, (args, res.output)


def test_kill_during_the_report_leaves_runs_csv(tmp_path, worlds, scheduler, monkeypatch):
    out = tmp_path / "ev"
    kill_at(monkeypatch, "lasercal.plots.evaluate.plot_outcomes")
    res = runner.invoke(app, _args(worlds[:1], out, scheduler, "--planner", "dwa"))
    assert res.exit_code == 130
    assert len(_rows(out)) == 1 and not (out / "outcomes.png").exists()
