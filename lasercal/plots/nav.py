"""Bird's-eye plots of navigation runs in the style of the paper's Fig. 11.

Functions take a matplotlib ``Axes`` and data and return the ``Axes``; matplotlib is imported
inside the functions (Agg-safe, never ``plt.show()``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from lasercal.frames import robot_to_world_xy
from lasercal.scene import World

if TYPE_CHECKING:
    from lasercal.sim.loop import SimResult

__all__ = ["plot_path", "plot_sim", "plot_world"]

# decisions (navigate's decisions.jsonl) and the stages of a simulated run (its event log)
_STAGE_COLORS = {"turn_left": "tab:blue", "turn_right": "tab:orange", "avoid_left": "tab:blue",
                 "avoid_right": "tab:orange", "pass_gap": "tab:purple",
                 "go_to_target": "tab:green", "keep_heading": "0.5", "arrived": "k", "dwa": "0.5",
                 "retrace": "tab:red"}


def plot_world(ax: Any, world: World) -> Any:
    """Draw a world's obstacles and target from above (frame W, metres).

    Parameters
    ----------
    ax : matplotlib Axes
    world : lasercal.scene.World

    Returns
    -------
    Axes
    """
    from matplotlib.patches import Circle, Polygon

    for cyl in world.cylinders:
        ax.add_patch(Circle(cyl.center, cyl.radius, fc="0.7", ec="k", lw=0.8))
    for box in world.boxes:
        hx, hy = box.size[0] / 2, box.size[1] / 2
        corners = robot_to_world_xy((box.center[0], box.center[1], box.yaw),
                                    [[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        ax.add_patch(Polygon(corners, closed=True, fc="0.7", ec="k", lw=0.8))
    for wall in world.walls:
        ax.plot([wall.start[0], wall.end[0]], [wall.start[1], wall.end[1]], "k-", lw=2)
    if world.target is not None:
        tg = world.target
        ax.add_patch(Circle(tg.position, tg.radius, fc=tuple(tg.color), ec="k", lw=0.8))
        ax.annotate("target", tg.position, textcoords="offset points", xytext=(6, 6))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return ax


def plot_path(
    ax: Any,
    poses: ArrayLike,
    *,
    decisions: list[str] | tuple[str, ...] | None = None,
    points_world: ArrayLike | None = None,
    footprint_radius_m: float | None = None,
    label: str = "trajectory",
) -> Any:
    """Trajectory from above, coloured by decision, with obstacle points (paper Fig. 11).

    Parameters
    ----------
    ax : matplotlib Axes
    poses : (N, 3) float array
        ``(x, y, theta)`` per state, metres and radians.
    decisions : sequence of str, optional
        Decision of each step (length N - 1 or N), used to colour the path segments.
    points_world : (M, 2) float array, optional
        Obstacle points seen on the way, frame W.
    footprint_radius_m : float, optional
        Draws the robot's footprint at the start and the end.
    label : str

    Returns
    -------
    Axes
    """
    from matplotlib.patches import Circle

    p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
    if points_world is not None:
        pw = np.asarray(points_world, dtype=np.float64).reshape(-1, 2)
        ax.plot(pw[:, 0], pw[:, 1], ".", ms=1.5, color="tab:red", alpha=0.4,
                label="obstacle points")
    ax.plot(p[:, 0], p[:, 1], "-", color="tab:red", lw=1.0, label=label)
    if decisions:
        names = list(decisions)
        for name in sorted(set(names)):
            idx = np.array([i for i, n in enumerate(names) if n == name])
            idx = idx[idx + 1 < len(p)]
            ax.plot(p[idx + 1, 0], p[idx + 1, 1], ".", ms=2.5,
                    color=_STAGE_COLORS.get(name, "0.3"), label=name)
    if footprint_radius_m:
        for q, ls in ((p[0], ":"), (p[-1], "-")):
            ax.add_patch(Circle(q[:2], footprint_radius_m, fill=False, ec="tab:red", ls=ls))
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=7, markerscale=3)
    return ax


def plot_sim(ax: Any, result: SimResult) -> Any:
    """A simulation run: the world, the true and dead-reckoned paths, the final event.

    Parameters
    ----------
    ax : matplotlib Axes
    result : lasercal.sim.loop.SimResult

    Returns
    -------
    Axes
    """
    plot_world(ax, result.world)
    plot_path(ax, result.poses, decisions=result.step_stages,
              footprint_radius_m=result.world.robot.footprint_radius_m, label="true path")
    ax.plot(result.odom[:, 0], result.odom[:, 1], "--", color="0.4", lw=0.8, label="odometry")
    ax.set_title(f"{result.outcome} after {result.time_s:.1f} s, path {result.path_length_m:.2f} m")
    # beside the axes: inside, it can cover the target's label
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=7, markerscale=3)
    return ax
