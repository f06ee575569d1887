"""Evaluation runs: scored as BARN scores them, spread over a Dask cluster, summarised."""

import re

import numpy as np
import pytest

from lasercal.errors import ConfigError, LasercalError
from lasercal.scene import RobotSpec, Target, World
from lasercal.sim import evaluate as ev
from lasercal.sim.evaluate import (
    EvalRun,
    EvalWorld,
    evaluate_runs,
    plan_runs,
    planner_configs,
    run_one,
    summarise,
)
from lasercal.sim.loop import PLANNERS, SimEvent, SimResult
from lasercal.sim.metrics import barn_metric, reference_length_m
from tests.sim._dask import OPEN, POST, local_cluster

WORLDS = [EvalWorld("open", OPEN), EvalWorld("post", POST)]
CONFIGS = planner_configs(["table1", "dwa"], time_limit_s=8.0, frame_scale=0.25)


@pytest.fixture(scope="module")
def cluster():
    with local_cluster() as c:
        yield c


def test_every_run_once_on_the_cluster_and_as_run_one_alone(cluster):
    from distributed import Client

    runs = plan_runs(WORLDS, CONFIGS, [0], "truth")
    assert len(runs) == 4
    with Client(cluster) as client:
        records = list(evaluate_runs(WORLDS, runs, CONFIGS, client=client))
    assert sorted(r.run for r in records) == sorted(runs)
    by_run = {r.run: r for r in records}
    assert {by_run[EvalRun("open", p, 0, "truth")].outcome for p in CONFIGS} == {"success"}
    assert {by_run[EvalRun("post", p, 0, "truth")].outcome for p in CONFIGS} == {"timeout"}
    # a run on a worker is the pure function's result
    alone = run_one(WORLDS[0], runs[0], CONFIGS[runs[0].planner])
    got = by_run[runs[0]]
    assert (got.outcome, got.time_s, got.path_length_m, got.stages) == (
        alone.outcome, alone.time_s, alone.path_length_m, alone.stages)
    # the open world has a reference path: BARN's metric of the run's own time
    ref = reference_length_m(OPEN)
    assert got.reference_length_m == ref and got.barn_metric == barn_metric(True, got.time_s, ref)
    assert by_run[EvalRun("post", "dwa", 0, "truth")].barn_metric is None


def test_a_run_the_cluster_lost_is_one_error_not_a_traceback(cluster, monkeypatch):
    from distributed import Client, Future
    from distributed.client import FutureCancelledError

    def lost(self, timeout=None):
        raise FutureCancelledError(self.key, reason="already forgotten")

    monkeypatch.setattr(Future, "result", lost)
    runs = plan_runs(WORLDS[:1], CONFIGS, [0], "truth")
    with Client(cluster) as client, pytest.raises(LasercalError, match="lost a run.*resumes"):
        list(evaluate_runs(WORLDS, runs, CONFIGS, client=client))


def test_success_radius_stops_the_clock_when_the_robot_first_comes_that_close():
    run = EvalRun("open", "table1", 0, "truth")
    plain = run_one(WORLDS[0], run, CONFIGS["table1"])
    barn = run_one(WORLDS[0], run, CONFIGS["table1"], success_radius_m=1.0)
    assert plain.sim_outcome == barn.sim_outcome == "reached" and barn.outcome == "success"
    assert barn.time_s < plain.time_s and barn.path_length_m < plain.path_length_m
    # the robot starts 1.5 m away and heads straight on: about 0.5 m to the 1 m circle
    assert barn.path_length_m == pytest.approx(0.5, abs=0.05)


def _fake_result(world, outcome, poses, detail=None):
    n = len(poses)
    t = np.arange(n) / 30.0
    return SimResult(outcome=outcome, t=t, poses=np.array(poses, float),
                     odom=np.array(poses, float), commands=np.zeros((n - 1, 2)),
                     decisions=("keep_heading",) * (n - 1), reasons=("",) * (n - 1),
                     step_stages=("keep_heading",) * (n - 1), n_obstacles=np.zeros(n - 1, int),
                     events=(SimEvent(float(t[-1]), outcome, detail or {}),), frames=(),
                     world=world)


@pytest.mark.parametrize(("sim_outcome", "detail", "radius", "outcome", "hit"), [
    ("collision", {"with": "cylinder3"}, None, "collision", "cylinder3"),
    ("stopped_short", {"distance_m": 0.8}, None, "timeout", ""),
    ("stopped_short", {"distance_m": 0.8}, 1.0, "success", ""),
    # the step that comes within the radius also collides: a collision
    ("collision", {"with": "wall0"}, 1.0, "collision", "wall0"),
])
def test_outcomes_are_barns_three(monkeypatch, sim_outcome, detail, radius, outcome, hit):
    world = World(target=Target((2.0, 0.0)))
    poses = [(0.0, 0.0, 0.0), (0.6, 0.0, 0.0), (1.2, 0.0, 0.0)]
    monkeypatch.setattr(ev, "simulate", lambda w, rig, config: _fake_result(
        w, sim_outcome, poses, detail))
    rec = run_one(EvalWorld("w", world), EvalRun("w", "table1", 0, "truth"), CONFIGS["table1"],
                  success_radius_m=radius)
    assert (rec.outcome, rec.hit, rec.sim_outcome) == (outcome, hit, sim_outcome)
    assert rec.time_s == pytest.approx(2 / 30) and rec.path_length_m == pytest.approx(1.2)


def test_the_planners_are_told_the_worlds_robot(monkeypatch):
    seen = []
    monkeypatch.setattr(ev, "simulate", lambda w, rig, config: seen.append(config) or
                        _fake_result(w, "timeout", [(0, 0, 0), (0.1, 0, 0)]))
    world = World(target=Target((2.0, 0.0)), robot=RobotSpec(footprint_radius_m=0.333,
                                                              width_m=0.43))
    run_one(EvalWorld("w", world), EvalRun("w", "dwa", 7, "pipeline"), CONFIGS["dwa"])
    (cfg,) = seen
    assert (cfg.sensor, cfg.rng, cfg.planner) == ("pipeline", 7, "dwa")
    assert cfg.policy.robot_width_m == 0.43 and cfg.dwa.robot_radius_m == 0.333
    assert cfg.time_limit_s == 8.0 and cfg.frame_scale == 0.25
    assert cfg.reach_tolerance_m == CONFIGS["dwa"].reach_tolerance_m
    run_one(EvalWorld("w", world), EvalRun("w", "dwa", 7, "pipeline"), CONFIGS["dwa"],
            success_radius_m=1.0)
    # with BARN's success radius the loop ends when the robot comes within it
    assert seen[1].reach_tolerance_m == pytest.approx(1.0 - seen[1].policy.d_s)


def test_summary_counts_and_intervals():
    def rec(planner, outcome, t):
        return ev.RunRecord(run=EvalRun("w", planner, int(t), "truth"), outcome=outcome,
                            time_s=t, path_length_m=2 * t, barn_metric=0.1 if outcome ==
                            "success" else 0.0, sim_outcome="reached", hit="",
                            straight_line_m=1.0, reference_length_m=1.0, stages=(), wall_s=1.0)

    recs = [rec("a", "success", 10), rec("a", "success", 20), rec("a", "collision", 3),
            rec("b", "timeout", 60)]
    s = summarise(recs)
    assert list(s) == ["a", "b"]
    a = s["a"]
    assert a.n == 3 and a.counts == {"success": 2, "collision": 1, "timeout": 0}
    assert a.mean_time_s == 15 and a.mean_path_length_m == 30
    assert a.mean_barn_metric == pytest.approx(0.2 / 3) and a.wall_s == 3
    assert a.rate("success") == pytest.approx(2 / 3)
    assert a.intervals["timeout"][0] == 0.0 and 0 < a.intervals["timeout"][1] < 1
    assert s["b"].mean_time_s is None and a.as_dict()["rates"]["collision"] == pytest.approx(1 / 3)


def test_planner_names_come_from_the_loop_and_bad_ones_are_refused():
    assert list(planner_configs(PLANNERS)) == list(PLANNERS)
    for bad in (["table1", "nope"], [], ["dwa", "dwa"]):
        with pytest.raises(ConfigError, match=re.escape(
                f"expected distinct names from {', '.join(PLANNERS)}")):
            planner_configs(bad)


def test_bad_runs_are_refused_before_any_cluster_starts():
    with pytest.raises(ConfigError, match="unknown world or planner"):
        evaluate_runs(WORLDS, [EvalRun("elsewhere", "dwa", 0, "truth")], CONFIGS)
    with pytest.raises(ConfigError, match="appear more than once"):
        evaluate_runs([WORLDS[0], WORLDS[0]], [], CONFIGS)
    with pytest.raises(ConfigError, match="only for the local cluster"):
        evaluate_runs(WORLDS, [], CONFIGS, client="tcp://127.0.0.1:1", n_workers=2)
    assert list(evaluate_runs(WORLDS, [], CONFIGS)) == []
    with pytest.raises(ConfigError, match="no target"):
        run_one(EvalWorld("w", World()), EvalRun("w", "dwa", 0, "truth"), CONFIGS["dwa"])
