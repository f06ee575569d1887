import json
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from lasercal.cli.main import app
from lasercal.io.outdir import MANIFEST_NAME

runner = CliRunner()


def test_help_and_version_read_on_their_own():
    out = runner.invoke(app, ["--version"])
    assert out.exit_code == 0 and out.stdout.startswith("lasercal ")
    for command in ("demo", "calibrate", "reconstruct", "navigate", "simulate", "render"):
        res = runner.invoke(app, [command, "--help"])
        assert res.exit_code == 0, command
        assert "--quiet" in res.stdout and "--json" in res.stdout, command
        # every command writes a folder (calibrate: its --report) as a whole
        assert "--force" in res.stdout, command
    for command in ("reconstruct", "navigate"):
        res = runner.invoke(app, [command, "--help"], env={"COLUMNS": "200"})
        assert "--strict" in res.stdout and "Exit 3" in res.stdout, command


def test_demo_runs_the_pipeline_on_calib_data_and_scores_it(tmp_path, shared_dir):
    res = runner.invoke(app, ["demo", str(tmp_path / "demo"), "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout)
    cal, rec, nav = s["calibration"], s["reconstruction"], s["navigation"]
    # calib_data's truth is known: the intrinsics issue's budget (0.2 %, 1 px) and the laser
    # issue's end-to-end depth budget (median 0.4 % on obstacle scenes).
    assert abs(cal["fx_err_pct"]) < 0.2 and abs(cal["fy_err_pct"]) < 0.2
    assert abs(cal["cx_err_px"]) < 1.0 and abs(cal["cy_err_px"]) < 1.0
    assert cal["normal_err_deg"] < 0.05
    assert rec["frames"] == 30 and rec["matched_points"] > 5000
    assert rec["median_depth_err_pct"] < 0.4
    assert nav["outcome"] == "reached"
    tool = shared_dir / "tools" / "check_outputs.py"
    for kind, path in (("rig", tmp_path / "demo" / "rig.yaml"),
                       ("reconstruct", tmp_path / "demo" / "reconstruct")):
        done = subprocess.run([sys.executable, str(tool), kind, str(path)], capture_output=True,
                              text=True)
        assert done.returncode == 0, done.stdout
    assert (tmp_path / "demo" / "simulate" / "trajectory.png").is_file()
    manifest = json.loads((tmp_path / "demo" / MANIFEST_NAME).read_text())
    assert manifest["command"] == "demo"
    assert {"rig.yaml", "calibration/summary.json", "reconstruct/points.ply",
            "simulate/trajectory.csv"} <= set(manifest["files"])


def test_demo_refuses_a_data_folder_without_truth(tmp_path):
    (tmp_path / "data").mkdir()
    res = runner.invoke(app, ["demo", str(tmp_path / "out"), "--data", str(tmp_path / "data")])
    assert res.exit_code == 2
    assert "rig.yaml" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "out").exists()


def test_demo_refuses_a_foreign_output_folder_before_any_work(tmp_path, monkeypatch):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    monkeypatch.setattr("lasercal.calib.pipeline.run_calibration",
                        lambda *a, **k: pytest.fail("calibrated into a refused folder"))
    res = runner.invoke(app, ["demo", str(out)])
    assert res.exit_code == 2 and "lasercal did not write it" in res.stderr
    assert [p.name for p in out.iterdir()] == ["keep.txt"]


def test_the_bundled_datas_coverage_warning_is_said_to_be_the_datas(tmp_path, monkeypatch):
    import warnings
    from types import SimpleNamespace

    import lasercal.demo
    from lasercal.calib.intrinsics import COVERAGE_WARNING
    from lasercal.errors import LasercalWarning

    def fake(data, out, **_):
        warnings.warn(f"{COVERAGE_WARNING}: top-left", LasercalWarning,
                      stacklevel=2)
        return SimpleNamespace(rows=[("calibrate", "RMS", "0.035 px", "noise")], files={},
                               summary={})

    monkeypatch.setattr(lasercal.demo, "run_demo", fake)
    res = runner.invoke(app, ["demo", str(tmp_path / "d")])
    assert res.exit_code == 0, res.output
    assert "note: the coverage warnings above are the bundled data's" in " ".join(
        res.stdout.split())
    # on the user's own data folder the warning is theirs: no note
    res = runner.invoke(app, ["demo", str(tmp_path / "d2"), "--data", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "note:" not in res.stdout
