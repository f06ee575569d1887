# ---
# jupyter:
#   jupytext:
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 4. Navigation: Table 1, the controllers, and the paper's experiment in simulation
#
# The paper's robot decides per frame from the obstacles of its local map (Table 1): with
# nothing in front within the safe distance it keeps its heading or goes to the target;
# otherwise it passes a gap wider than itself (virtual target at the gap's midpoint), or turns
# to the side that needs the shorter detour. Turns use eq 21, set points eq 22
# (`docs/paper-errata.md` has the corrected forms; eq 19-20 are the differential drive). At the end,
# the paper's Fig. 11 world runs in closed loop: rendered frames -> stripe -> local map ->
# Table 1 -> wheels -> the robot moves -> the next frame.

# %%
# %matplotlib inline
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import lasercal

DATA = Path(lasercal.__file__).resolve().parents[1] / "calib_data"
plt.rcParams["figure.dpi"] = 80
print("lasercal", lasercal.__version__, "data in", DATA)

# %% [markdown]
# ## Table 1 on hand-made local maps
#
# A `FrameMap` is what the perception side hands the policy each frame. Here we build them by
# hand: a floor return at the free range in every column except where an obstacle stands.
# Obstacle sides are robot-frame `y`, left positive.

# %%
from lasercal import FrameMap, PolicyConfig, decide
from lasercal.nav.policy import PolicyState, wheel_command
from lasercal.nav.table1 import table1_decision
from lasercal.sensing.localmap import Obstacle


def make_map(obstacles, free_range_m=1.4, n_columns=160, half_fov_rad=0.5):
    """A FrameMap whose scan sees `obstacles` (as flat fronts at near_m) and floor elsewhere."""
    b = np.linspace(half_fov_rad, -half_fov_rad, n_columns)       # left to right
    r = np.full(n_columns, free_range_m / np.cos(b))
    floor = np.ones(n_columns, bool)
    for o in obstacles:
        y = o.near_m * np.tan(b)
        inside = (y <= o.left_m) & (y >= o.right_m) & (o.near_m / np.cos(b) < r)
        r[inside] = o.near_m / np.cos(b[inside])
        floor[inside] = False
    pts = np.column_stack([r * np.cos(b), r * np.sin(b), np.where(floor, 0.0, 0.1)])
    return FrameMap(obstacles=tuple(obstacles), free_range_m=free_range_m, scan_bearing_rad=b,
                    scan_range_m=r * np.cos(b), scan_hit=np.ones(n_columns, bool),
                    scan_floor=floor, points_robot=pts, point_floor=floor,
                    scan_index=np.arange(n_columns))


def obstacle(left, right, near, cut=(False, False)):
    return Obstacle(left_m=left, right_m=right, near_m=near, width_m=left - right,
                    left_cut=cut[0], right_cut=cut[1], n_points=30)


cases = {
    "nothing near": [obstacle(0.3, -0.2, 1.2)],
    "left of centre": [obstacle(0.35, -0.1, 0.6)],
    "right of centre": [obstacle(0.1, -0.4, 0.6)],
    "two with a gap": [obstacle(0.9, 0.15, 0.6), obstacle(-0.45, -0.9, 0.65)],
    "wall, cut left": [obstacle(0.7, -0.2, 0.5, cut=(True, False))],
}
cfg = PolicyConfig()
print(f"robot width {cfg.robot_width_m} m, safe distance {cfg.table1.safe_distance_m} m\n")
maps = {}
for name, obs in cases.items():
    maps[name] = make_map(obs)
    d = table1_decision(maps[name].obstacles, robot_width_m=cfg.robot_width_m, config=cfg.table1)
    print(f"{name:>16}: {d.kind.value:>12}  d_l={d.d_l_bar:5.2f} d_r={d.d_r_bar:5.2f}  "
          f"{d.reason}")

# %% [markdown]
# `table1_decision` is the rule alone. `decide` is what the robot runs: the same rule plus the
# target, obstacle memory, a committed detour, footprint checks and the handling of frames
# without a stripe, carried in a `PolicyState` from frame to frame. Here one frame each, from a
# fresh state, with a target 3 m ahead, and the wheel speeds it commands.

# %%
from lasercal.plots.localmap import plot_birdseye

fig, axes = plt.subplots(1, len(maps), figsize=(18, 4))
for ax, (name, fm) in zip(axes, maps.items(), strict=True):
    dec, state = decide(fm, (3.0, 0.0), PolicyState(), odom_pose=(0.0, 0.0, 0.0), config=cfg)
    cmd = wheel_command(dec, config=cfg)
    print(f"{name:>16}: {dec.kind.value:>12}  wheels L {cmd.omega_l:5.2f} R {cmd.omega_r:5.2f}"
          f" rad/s  ({dec.reason})")
    plot_birdseye(ax, fm, title=f"{name}: {dec.kind.value}")
    ax.get_legend().remove()
    if dec.goal_robot is not None:
        ax.plot(-dec.goal_robot[1], min(dec.goal_robot[0], 1.5), "g*", ms=12)
fig.tight_layout()
plt.show()

# %% [markdown]
# ## The controllers
#
# Eq 21 turns with fixed wheel speeds `g1 +- g2`; eq 22 drives to a set point with a
# distance term `g3 e_d` and a heading term `g4 e_theta`. Integrated with the differential
# drive (eq 19-20) from the origin, each set point is approached and reached `d_s` short.

# %%
from lasercal import T_world_robot, apply_transform, invert_transform
from lasercal.nav.control import ControlConfig, setpoint_command, turn_command
from lasercal.nav.kinematics import DriveSpec, integrate_pose

ctl, drive, dt = ControlConfig(), DriveSpec(), 1 / 30
for side in ("left", "right"):
    c = turn_command(side, config=ctl)
    print(f"turn {side:>5} (eq 21): wheels L {c.omega_l:.1f}, R {c.omega_r:.1f} rad/s")

fig, ax = plt.subplots(figsize=(7, 5))
for goal in [(1.5, 0.0), (1.2, 0.8), (1.0, -0.6), (0.4, 1.0)]:
    pose, path = np.zeros(3), [np.zeros(3)]
    for _ in range(300):                   # 10 s at 30 Hz
        g = apply_transform(invert_transform(T_world_robot(*pose)), np.array([[*goal, 0.0]]))[0]
        c = setpoint_command(g[:2], d_s=0.3, config=ctl)
        pose = integrate_pose(pose, c.omega_l, c.omega_r, dt, drive=drive)
        path.append(pose)
    path = np.array(path)
    miss = np.hypot(*(path[-1, :2] - goal))
    ax.plot(path[:, 0], path[:, 1], label=f"goal {goal}: stops {miss:.2f} m short")
    ax.plot(*goal, "k*")
ax.set_aspect("equal")
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
ax.set_title("eq 22 set-point control from the origin (d_s = 0.3 m)")
ax.legend(fontsize=8)
plt.show()

# %% [markdown]
# ## The paper's experiment in closed-loop simulation
#
# `lasercal/sim/worlds/paper_fig11.yaml`: another robot ahead, an office chair beyond it, the
# green target marker behind both. The simulator renders each frame in the renderer's fast
# mode, runs the full image pipeline (stripe -> triangulation -> local map, plus the target
# detector), Table 1 with its additions, and moves the robot with the commanded wheel speeds.
#
# To keep this notebook within a minute on one core the camera is rendered at half scale
# (`frame_scale=0.5`, 320x240; intrinsics scale with it), and the run stops after 40 s of
# simulated time (`time_limit_s=40`, ending as `timeout`; the robot needs about 18 s).
# `lasercal simulate paper_fig11 --frame-scale 1` runs at full scale: when this notebook was
# written both scales reached the target along the same path and stages (round the robot on the
# left, round the chair on the right), the full-scale run taking about three times as long.

# %%
import time

from lasercal import SimConfig, load_world, simulate
from lasercal.plots.nav import plot_sim
from lasercal.sim.outputs import sim_summary
from lasercal.sim.worlds import world_path

world = load_world(world_path("paper_fig11"))
t0 = time.perf_counter()
result = simulate(world, config=SimConfig(frame_scale=0.5, time_limit_s=40.0, rng=0))
print(f"simulated {result.time_s:.1f} s in {time.perf_counter() - t0:.1f} s of CPU time")
s = sim_summary(result)
for k in ("outcome", "time_s", "path_length_m", "straight_line_m", "n_steps", "final_pose"):
    print(f"{k:>16}: {s[k]}")
print("stages:", " -> ".join(s["stages"]))

# %%
fig, ax = plt.subplots(figsize=(10, 5))
plot_sim(ax, result)
plt.show()

# %% [markdown]
# ## The event log
#
# What happened and why, in simulated time: each change of stage with the rule that fired,
# and the final outcome (`reached`, `collision` or `timeout`). `lasercal simulate` writes the
# same log as JSON lines (`events_jsonl`).

# %%
for e in result.events:
    detail = ", ".join(f"{k}={v}" for k, v in e.detail.items())
    print(f"{e.t:6.2f} s  {e.kind:>10}  {detail}")
