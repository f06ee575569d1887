import json

from lasercal.scene import Target, World
from lasercal.sim.loop import SimConfig, simulate
from lasercal.sim.outputs import events_jsonl, sim_summary, trajectory_csv

TRUTH = SimConfig(sensor="truth", frame_scale=0.5, time_limit_s=40)


def test_trajectory_events_and_summary():
    res = simulate(World(target=Target((1.2, 0.0))), config=TRUTH)
    lines = trajectory_csv(res).splitlines()
    assert lines[0].startswith("t,x,y,theta") and len(lines) == len(res.t) + 1
    events = [json.loads(x) for x in events_jsonl(res).splitlines()]
    assert events[0]["kind"] == "start" and events[-1]["kind"] == "reached"
    summary = sim_summary(res)
    assert summary["outcome"] == "reached" and summary["n_steps"] == len(res.decisions)
    assert abs(summary["path_length_m"] - res.path_length_m) < 1e-3
