"""Planners over many worlds and seeds: one pure function per run, the runs spread over Dask.

A run is a world, a planner, a seed and a sensor (:class:`EvalRun`); :func:`run_one` runs it
with :func:`lasercal.sim.loop.simulate` and returns its :class:`RunRecord`. Each planner label
maps to a :class:`~lasercal.sim.loop.SimConfig` (:func:`planner_configs` for the loop's own
planners; a caller may add variants, such as a DWA with another memory); the run sets its
sensor and seed, and tells the planners the world's robot (:func:`lasercal.sim.loop.for_robot`).

Outcomes are BARN's three: ``success``, ``collision`` or ``timeout``. A run that stops for good
short of the target (the loop's ``stopped_short``) would stand there until the time runs out,
so it is a ``timeout``; the loop's own outcome is kept beside it. With ``success_radius_m``
(BARN: 1 m) a run succeeds the first time the robot's centre comes that close to the target,
before any collision, and its time and path end there, as BARN's ``run.py`` stops the clock;
without it the loop's ``reached`` (within ``d_s`` plus its tolerance) is the success.

:func:`evaluate_runs` submits every run to a Dask cluster (``dask.distributed``: a
:class:`~distributed.LocalCluster` on this machine's cores by default, or the scheduler at an
address) and yields the records as they finish, in finishing order.
"""

from __future__ import annotations

import contextlib
import os
import time
from concurrent.futures import CancelledError
from collections.abc import Generator, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from lasercal.errors import ConfigError, LasercalError
from lasercal.rig import Rig
from lasercal.scene import World
from lasercal.sim.loop import PLANNERS, SimConfig, SimResult, for_robot, simulate
from lasercal.sim.metrics import barn_metric, reference_length_m, wilson_interval

if TYPE_CHECKING:
    from distributed import Client

__all__ = ["OUTCOMES", "EvalRun", "EvalWorld", "PlannerSummary", "RunRecord", "evaluate_runs",
           "plan_runs", "planner_configs", "run_one", "summarise"]

#: A run's outcomes, BARN's three.
OUTCOMES = ("success", "collision", "timeout")
_OUTCOME_OF = {"reached": "success", "collision": "collision", "timeout": "timeout",
               "stopped_short": "timeout"}


@dataclass(frozen=True)
class EvalWorld:
    """A world under a name (the ``world`` column of ``runs.csv``), with its rig.

    Parameters
    ----------
    name : str
    world : World
    rig : Rig or None
        None: :func:`lasercal.sim.loop.default_sim_rig`.
    """

    name: str
    world: World
    rig: Rig | None = None


@dataclass(frozen=True, order=True)
class EvalRun:
    """One run's identity: the key a resumed evaluation skips when ``runs.csv`` has it."""

    world: str
    planner: str
    seed: int
    sensor: str


@dataclass(frozen=True)
class RunRecord:
    """A finished run, one row of ``runs.csv``.

    Parameters
    ----------
    run : EvalRun
    outcome : str
        ``success``, ``collision`` or ``timeout`` (module docstring).
    time_s, path_length_m : float
        Simulated time and true path length to the success, the collision or the time limit.
    barn_metric : float or None
        :func:`lasercal.sim.metrics.barn_metric`; None when the world has no reference path.
    sim_outcome : str
        The loop's own outcome (``reached``, ``collision``, ``stopped_short``, ``timeout``).
    hit : str
        What the robot collided with (``cylinder12``), else empty.
    straight_line_m : float
        Start-to-target distance.
    reference_length_m : float or None
        Reference path length (:func:`lasercal.sim.metrics.reference_length_m`).
    stages : tuple of str
        :meth:`lasercal.sim.loop.SimResult.stages`.
    wall_s : float
        Wall-clock time of the run, seconds.
    """

    run: EvalRun
    outcome: str
    time_s: float
    path_length_m: float
    barn_metric: float | None
    sim_outcome: str
    hit: str
    straight_line_m: float
    reference_length_m: float | None
    stages: tuple[str, ...]
    wall_s: float


@dataclass(frozen=True)
class PlannerSummary:
    """Outcome counts of one planner's runs with 95 % Wilson intervals (sampling error only).

    Parameters
    ----------
    n : int
        Runs.
    counts : dict
        ``{"success": k, "collision": k, "timeout": k}``.
    intervals : dict
        The same keys: ``(low, high)`` of each rate.
    mean_time_s, mean_path_length_m : float or None
        Over the successful runs (None without one).
    mean_barn_metric : float or None
        Over the runs whose world has a reference path, failures scoring 0 (None without one).
    wall_s : float
        Wall-clock seconds summed over the runs.
    """

    n: int
    counts: dict[str, int]
    intervals: dict[str, tuple[float, float]]
    mean_time_s: float | None
    mean_path_length_m: float | None
    mean_barn_metric: float | None
    wall_s: float

    def rate(self, outcome: str) -> float:
        """Fraction of runs with ``outcome`` (NaN without runs)."""
        return self.counts[outcome] / self.n if self.n else float("nan")

    def as_dict(self) -> dict[str, Any]:
        """JSON-able view, rates included."""
        return {**asdict(self), "rates": {k: self.rate(k) for k in OUTCOMES}}


def planner_configs(planners: Iterable[str], *, time_limit_s: float = 60.0,
                    frame_scale: float = 0.5, laser_fan_deg: float = 70.0
                    ) -> dict[str, SimConfig]:
    """A :class:`~lasercal.sim.loop.SimConfig` for each of the loop's planners named.

    Parameters
    ----------
    planners : iterable of str
        Names from :data:`lasercal.sim.loop.PLANNERS`.
    time_limit_s, frame_scale, laser_fan_deg : float
        As :class:`~lasercal.sim.loop.SimConfig`.

    Returns
    -------
    dict
        Planner name -> config, in the order given.

    Raises
    ------
    ConfigError
        For an unknown or repeated name, or no name at all.

    Examples
    --------
    >>> sorted(planner_configs(["dwa", "table1"]))
    ['dwa', 'table1']
    """
    names = list(planners)
    unknown = [p for p in names if p not in PLANNERS]
    if unknown or not names or len(set(names)) != len(names):
        raise ConfigError(f"planners: got {', '.join(names) or 'none'}; expected distinct names "
                          f"from {', '.join(PLANNERS)}")
    return {p: SimConfig(planner=cast(Any, p), time_limit_s=time_limit_s,
                         frame_scale=frame_scale, laser_fan_deg=laser_fan_deg) for p in names}


def plan_runs(worlds: Sequence[EvalWorld], planners: Iterable[str], seeds: Iterable[int],
              sensor: str) -> list[EvalRun]:
    """Every (world, planner, seed) with one sensor, world by world.

    Parameters
    ----------
    worlds : sequence of EvalWorld
    planners : iterable of str
    seeds : iterable of int
    sensor : str
        ``pipeline`` or ``truth``.

    Returns
    -------
    list of EvalRun
    """
    planners, seeds = list(planners), list(seeds)
    return [EvalRun(w.name, p, int(s), sensor) for w in worlds for p in planners for s in seeds]


def run_one(world: EvalWorld, run: EvalRun, config: SimConfig, *,
            success_radius_m: float | None = None) -> RunRecord:
    """Run one simulation and score it (module docstring: outcomes, success radius).

    Parameters
    ----------
    world : EvalWorld
        ``run.world`` names it.
    run : EvalRun
    config : SimConfig
        The planner label's config; ``sensor``, ``rng`` and the robot's size are set from the
        run and the world.
    success_radius_m : float, optional
        BARN's success: the robot's centre this close to the target (metres). The loop's
        ``reach_tolerance_m`` is raised to end the run there.

    Returns
    -------
    RunRecord

    Raises
    ------
    ConfigError
        If the world has no target or the robot starts inside an obstacle.
    """
    if world.world.target is None:
        raise ConfigError(f"{world.name}: the world has no target; evaluate needs a goal")
    cfg = replace(for_robot(config, world.world.robot), sensor=cast(Any, run.sensor),
                  rng=run.seed)
    if success_radius_m is not None:  # the loop ends there too: nothing after it counts
        cfg = replace(cfg, reach_tolerance_m=max(cfg.reach_tolerance_m,
                                                 success_radius_m - cfg.policy.d_s))
    t0 = time.perf_counter()
    result = simulate(world.world, world.rig, config=cfg)
    wall_s = time.perf_counter() - t0
    outcome, i_end = _outcome(result, success_radius_m)
    ref = reference_length_m(world.world)
    t_end = float(result.t[i_end])
    steps = np.diff(result.poses[: i_end + 1, :2], axis=0)
    end = result.events[-1].detail if result.events else {}
    return RunRecord(
        run=run, outcome=outcome, time_s=t_end, path_length_m=float(np.sum(np.hypot(*steps.T))),
        barn_metric=None if ref is None else barn_metric(outcome == "success", t_end, ref),
        sim_outcome=result.outcome, hit=str(end.get("with", "")) if result.outcome == "collision"
        else "", straight_line_m=result.straight_line_m, reference_length_m=ref,
        stages=tuple(result.stages()), wall_s=wall_s)


def _outcome(result: SimResult, success_radius_m: float | None) -> tuple[str, int]:
    """The run's outcome and the index of the state it ends at."""
    last = len(result.t) - 1
    target = result.world.target
    if success_radius_m is not None and target is not None:
        dist = np.hypot(*(result.poses[:, :2] - np.asarray(target.position)).T)
        inside = np.flatnonzero(dist <= success_radius_m)
        # a collision on the step that also comes within the radius is a collision
        if inside.size and not (inside[0] == last and result.outcome == "collision"):
            return "success", int(inside[0])
    return _OUTCOME_OF[result.outcome], last


def evaluate_runs(worlds: Sequence[EvalWorld], runs: Sequence[EvalRun],
                  configs: Mapping[str, SimConfig], *, success_radius_m: float | None = None,
                  client: Client | str | None = None,
                  n_workers: int | None = None) -> Generator[RunRecord, None, None]:
    """Run every run on a Dask cluster; yield each record as it finishes.

    The worlds are sent to the workers once each; every run is a task of :func:`run_one`.
    Closing the iterator early (an error, Ctrl-C) cancels the runs not yet finished and closes
    the cluster it started.

    Parameters
    ----------
    worlds : sequence of EvalWorld
        Distinct names.
    runs : sequence of EvalRun
        Their ``world`` and ``planner`` must be in ``worlds`` and ``configs``.
    configs : mapping
        Planner label -> SimConfig.
    success_radius_m : float, optional
        As :func:`run_one`.
    client : distributed.Client, str or None
        A connected client, a scheduler address (``tcp://host:8786``), or None for a
        ``LocalCluster`` of ``n_workers`` single-threaded worker processes.
    n_workers : int, optional
        Workers of the local cluster (default: the CPU count); only with ``client=None``.

    Yields
    ------
    RunRecord

    Raises
    ------
    ConfigError
        For a run naming an unknown world or planner, repeated world names, or ``n_workers``
        with a client.
    """
    by_name = _check_runs(worlds, runs, configs)
    if n_workers is not None and (client is not None or n_workers < 1):
        raise ConfigError("n_workers: a positive count, and only for the local cluster (a "
                          "scheduler address brings its own workers)")
    return _stream(by_name, runs, configs, success_radius_m, client, n_workers)


def _stream(by_name: dict[str, EvalWorld], runs: Sequence[EvalRun],
            configs: Mapping[str, SimConfig], success_radius_m: float | None,
            client: Client | str | None, n_workers: int | None
            ) -> Generator[RunRecord, None, None]:
    if not runs:
        return
    with _connect(client, n_workers) as cl:
        from distributed import as_completed

        used = sorted({r.world for r in runs})
        shared = dict(zip(used, cl.scatter([by_name[n] for n in used]), strict=True))
        futures = [cl.submit(run_one, shared[r.world], r, configs[r.planner],
                             success_radius_m=success_radius_m, pure=False) for r in runs]
        try:
            for fut in as_completed(futures):
                try:
                    yield fut.result()
                except CancelledError:   # the cluster dropped it: a worker died with its data
                    raise LasercalError(
                        "evaluate: the Dask cluster lost a run (a worker was killed or ran out "
                        "of memory); the runs finished before it are kept, and the same "
                        "command resumes from them") from None
        finally:
            cl.cancel(futures)


def _check_runs(worlds: Sequence[EvalWorld], runs: Sequence[EvalRun],
                configs: Mapping[str, SimConfig]) -> dict[str, EvalWorld]:
    by_name = {w.name: w for w in worlds}
    if len(by_name) != len(worlds):
        names = [w.name for w in worlds]
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ConfigError(f"worlds: the name(s) {', '.join(twice)} appear more than once")
    for r in runs:
        if r.world not in by_name or r.planner not in configs:
            raise ConfigError(f"run {r}: unknown world or planner (worlds: "
                              f"{', '.join(by_name)}; planners: {', '.join(configs)})")
    return by_name


@contextlib.contextmanager
def _connect(client: Client | str | None, n_workers: int | None) -> Iterator[Client]:
    from distributed import Client, LocalCluster

    if client is not None and not isinstance(client, str):
        yield client
        return
    with contextlib.ExitStack() as stack:
        if client is None:
            # one thread per worker: a run is Python and numpy bound by the GIL; ":0", a free
            # port for the scheduler's web pages (8787 may be another cluster's)
            cluster = stack.enter_context(LocalCluster(
                n_workers=n_workers or os.cpu_count() or 1, threads_per_worker=1,
                processes=True, dashboard_address=":0"))
            client = cluster.scheduler_address
        yield stack.enter_context(Client(client))


def summarise(records: Iterable[RunRecord]) -> dict[str, PlannerSummary]:
    """Outcome counts and rates per planner label, in order of first appearance.

    Parameters
    ----------
    records : iterable of RunRecord

    Returns
    -------
    dict
        Planner label -> PlannerSummary.
    """
    groups: dict[str, list[RunRecord]] = {}
    for r in records:
        groups.setdefault(r.run.planner, []).append(r)
    return {p: _summary(rows) for p, rows in groups.items()}


def _summary(rows: list[RunRecord]) -> PlannerSummary:
    counts = {k: sum(r.outcome == k for r in rows) for k in OUTCOMES}
    ok = [r for r in rows if r.outcome == "success"]
    scored = [r.barn_metric for r in rows if r.barn_metric is not None]
    return PlannerSummary(
        n=len(rows), counts=counts,
        intervals={k: wilson_interval(v, len(rows)) for k, v in counts.items()},
        mean_time_s=float(np.mean([r.time_s for r in ok])) if ok else None,
        mean_path_length_m=float(np.mean([r.path_length_m for r in ok])) if ok else None,
        mean_barn_metric=float(np.mean(scored)) if scored else None,
        wall_s=float(sum(r.wall_s for r in rows)))
