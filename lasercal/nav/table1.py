"""The obstacle avoidance criterion of the paper (Table 1) on one frame's local map.

Table 1 of "Real-Time Obstacle Avoidance by Visually Recognizing Laser Patterns"
(``docs/paper-errata.md``): with no obstacle within the safe distance, keep the heading or go to
the target when it is known; otherwise compute per obstacle the lateral distances ``d_l, d_r`` of
its left and right sides, take ``d̄_l`` of the leftmost obstacle and ``d̄_r`` of the rightmost, and
for each adjacent pair the free width ``d_p`` and the lateral distance ``d_m`` to its midpoint;
pass a gap (virtual target at its midpoint, eq 22) if some ``d_p >`` robot width with
``d_m < d̄_l`` and ``d_m < d̄_r``, else turn right if ``d̄_l >= d̄_r``, else left (eq 21).

Signs and magnitudes. Obstacle sides are robot-frame ``y`` (left positive, ``left_m >= right_m``).
``d̄_l = left_m`` of the leftmost obstacle is the sideways shift the robot needs to clear
everything on the left, and ``d̄_r = -right_m`` of the rightmost the shift to clear on the right:
both are positive when the obstacles straddle the centre line, and a negative value means that
side is already clear. ``d_p`` is a width (``>= 0``) and ``d_m = |y_mid|``. So "turn right if
``d̄_l >= d̄_r``" reads: go round on the side that needs the shorter detour.

Two readings of the table, each a field of :class:`Table1Config`:

- *Cut sides*: an obstacle side cut by the image edge (paper Sec 5: "calculated from what the
  vision system can observe") may continue beyond it, so its detour counts as unbounded in
  Table 1's comparison.
- *Front corridor*: only obstacles within the safe distance that overlap the robot's swept
  corridor ``|y| <= width/2 + corridor_margin_m`` trigger avoidance (Table 1's "in front"); all
  obstacles within the safe distance enter ``d̄_l, d̄_r`` and the gaps.

Table 1 decides from one frame and has no plan beyond it; :mod:`lasercal.nav.policy` adds a
memory and a committed detour, and every decision keeps Table 1's reason and
``d_l, d_r, d_p, d_m``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol

import numpy as np

from lasercal.errors import require_positive

__all__ = ["Decision", "NavDecision", "Table1Config", "table1_decision"]


class Decision(StrEnum):
    """What the robot does this frame."""

    KEEP_HEADING = "keep_heading"
    PASS_GAP = "pass_gap"
    TURN_LEFT = "turn_left"
    TURN_RIGHT = "turn_right"
    GO_TO_TARGET = "go_to_target"
    ARRIVED = "arrived"
    RETRACE = "retrace"  # the policy's, not Table 1's: back along the trail (nav.retrace)


class _ObstacleLike(Protocol):
    left_m: float
    right_m: float
    near_m: float
    left_cut: bool
    right_cut: bool


@dataclass(frozen=True)
class Table1Config:
    """Parameters of Table 1 (module docstring); the robot width is the policy's.

    Parameters
    ----------
    safe_distance_m : float
        Obstacles nearer than this (forward distance ``near_m``) trigger avoidance.
    corridor_margin_m : float
        Added to half the width to decide whether an obstacle is "in front".
    gap_margin_m : float
        A gap must exceed the robot width plus this: an obstacle's side seen by the stripe is
        where the sheet grazes it, so a round obstacle is a little wider than it looks.
    gap_lookahead_m : float
        The virtual target sits this far beyond the nearer gap edge, on the gap's midline.
    """

    safe_distance_m: float = 0.8
    corridor_margin_m: float = 0.05
    gap_margin_m: float = 0.05
    gap_lookahead_m: float = 0.4

    def __post_init__(self) -> None:
        require_positive(self, "safe_distance_m")


@dataclass(frozen=True)
class NavDecision:
    """One frame's decision with its reason and the quantities it used.

    Table 1 fills the kind, the reason and ``d̄_l, d̄_r, d_p, d_m``; the policy's additions
    (:mod:`lasercal.nav.policy`) refine the kind and fill the set point's ``d_s``, the
    ``forward_scale``, the ``heading_error`` and the ``detour`` side.

    Parameters
    ----------
    kind : Decision
    reason : str
        Human-readable why, naming the rule that fired.
    d_l_bar, d_r_bar : float
        Table 1's ``d̄_l``, ``d̄_r`` (signed shifts to clear left and right, metres); NaN if no
        obstacle was considered.
    d_p, d_m : float
        Width of the chosen (or best) gap and the lateral distance to its midpoint; NaN if none.
    goal_robot : (2,) tuple or None
        Set point of eq 22 in the robot frame (target or virtual gap target).
    d_s : float
        Stop distance for the set point (``d_s`` for the target, 0 for a gap).
    forward_scale : float
        Factor on the forward part of the command (slow-down, stop, turn in place).
    sides : tuple of (d_l, d_r)
        Per considered obstacle, ``(left_m, right_m)``, left to right.
    any_cut : bool
        A considered obstacle was cut by the image edge, so ``d̄`` is a lower bound (paper Sec 5).
    heading_error : float
        For ``keep_heading``: the pre-determined direction minus the current heading, radians.
    detour : {"left", "right"} or None
        Side of the goal line of the detour this decision belongs to (None outside one): the
        stage of a run is "avoid left" through the turns and the steering of one detour.
    arc : (2,) tuple or None
        For ``retrace``: the arc to drive over the next control period, signed path length
        (metres, negative backward) and turn (radians).
    """

    kind: Decision
    reason: str
    d_l_bar: float = float("nan")
    d_r_bar: float = float("nan")
    d_p: float = float("nan")
    d_m: float = float("nan")
    goal_robot: tuple[float, float] | None = None
    d_s: float = 0.0
    forward_scale: float = 1.0
    sides: tuple[tuple[float, float], ...] = field(default_factory=tuple)
    any_cut: bool = False
    heading_error: float = 0.0
    detour: str | None = None
    arc: tuple[float, float] | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-able view (NaN as None)."""
        def num(x: float) -> float | None:
            return None if not np.isfinite(x) else round(float(x), 4)

        return {
            "decision": self.kind.value, "reason": self.reason, "d_l_bar": num(self.d_l_bar),
            "d_r_bar": num(self.d_r_bar), "d_p": num(self.d_p), "d_m": num(self.d_m),
            "goal_robot": None if self.goal_robot is None else [num(v) for v in self.goal_robot],
            "forward_scale": num(self.forward_scale), "any_cut": self.any_cut,
            "detour": self.detour,
        }


def table1_decision(
    obstacles: tuple[_ObstacleLike, ...] | list[_ObstacleLike],
    *,
    robot_width_m: float,
    config: Table1Config = Table1Config(),
) -> NavDecision:
    """Table 1 on one frame's obstacles, without memory: pass a gap, turn, or keep the heading.

    Parameters
    ----------
    obstacles : sequence of Obstacle
        ``lasercal.sensing.localmap.Obstacle``-like: ``left_m >= right_m`` (robot y, left positive),
        ``near_m`` forward distance, ``left_cut``/``right_cut``.
    robot_width_m : float
        Robot width, metres: a gap must be wider, and it sets the corridor "in front".
    config : Table1Config

    Returns
    -------
    NavDecision
        ``keep_heading`` when nothing in front is within the safe distance; else ``pass_gap``
        with the virtual target, or ``turn_left``/``turn_right`` (the raw Table 1 choice).

    Examples
    --------
    >>> from types import SimpleNamespace as O
    >>> ob = O(left_m=0.3, right_m=-0.1, near_m=0.6, left_cut=False, right_cut=False)
    >>> table1_decision([ob], robot_width_m=0.4).kind.value  # clearing right needs 0.1 m, left 0.3
    'turn_right'
    """
    near = sorted((o for o in obstacles if o.near_m < config.safe_distance_m),
                  key=lambda o: -(o.left_m + o.right_m))
    half = robot_width_m / 2 + config.corridor_margin_m
    front = [o for o in near if o.right_m <= half and o.left_m >= -half]
    if not front:
        return NavDecision(Decision.KEEP_HEADING, "no obstacle in front within the safe distance")
    d_l_bar, d_r_bar = float(near[0].left_m), float(-near[-1].right_m)
    sides = tuple((float(o.left_m), float(o.right_m)) for o in near)
    any_cut = bool(near[0].left_cut or near[-1].right_cut)
    common: dict[str, Any] = dict(d_l_bar=d_l_bar, d_r_bar=d_r_bar, sides=sides, any_cut=any_cut)
    # A side cut by the image edge continues beyond it for all we know: its detour is unbounded.
    eff_l = np.inf if near[0].left_cut else d_l_bar
    eff_r = np.inf if near[-1].right_cut else d_r_bar
    gap = _best_gap(near, eff_l, eff_r, robot_width_m + config.gap_margin_m, config)
    if gap is not None:
        d_p, y_mid, x_goal = gap
        return NavDecision(Decision.PASS_GAP,
                           f"gap {d_p:.2f} m > width, midpoint {abs(y_mid):.2f} m inside both"
                           " sides",
                           d_p=d_p, d_m=abs(y_mid), goal_robot=(x_goal, y_mid), **common)
    cut = " (cut side: unbounded)" if any_cut else ""
    if eff_l >= eff_r:
        return NavDecision(Decision.TURN_RIGHT, f"d_l {d_l_bar:.2f} >= d_r {d_r_bar:.2f} m{cut}",
                           **common)
    return NavDecision(Decision.TURN_LEFT, f"d_l {d_l_bar:.2f} < d_r {d_r_bar:.2f} m{cut}",
                       **common)


def _best_gap(
    near: list[_ObstacleLike], d_l_bar: float, d_r_bar: float, min_width_m: float,
    config: Table1Config,
) -> tuple[float, float, float] | None:
    """Passable gap between adjacent obstacles nearest the centre line: (d_p, y_mid, x_goal)."""
    best: tuple[float, float, float] | None = None
    for a, b in zip(near[:-1], near[1:], strict=True):  # a is left of b
        d_p = float(a.right_m - b.left_m)
        y_mid = float(a.right_m + b.left_m) / 2
        if d_p > min_width_m and abs(y_mid) < d_l_bar and abs(y_mid) < d_r_bar:
            x_goal = float(max(a.near_m, b.near_m)) + config.gap_lookahead_m
            if best is None or abs(y_mid) < abs(best[1]):
                best = (d_p, y_mid, x_goal)
    return best
