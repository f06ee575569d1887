"""Seeded BARN-style random worlds: the navigation benchmark's fields."""

from __future__ import annotations

import numpy as np

from lasercal.scene import Box, Cylinder, RobotSpec, Target, Wall, World

__all__ = ["random_world"]


def random_world(
    rng: int | np.random.Generator | None,
    *,
    n_cylinders: int = 10,
    n_boxes: int = 2,
    walls: bool = True,
    length_m: float = 6.0,
    width_m: float = 3.0,
    clear_m: float = 0.6,
) -> World:
    """A BARN-style field: random cylinders and boxes between a start and a target, side walls.

    The robot starts at the origin facing +x; the target is ``length_m`` ahead with a small
    random lateral offset. Obstacles keep ``clear_m`` from the start, the target and each other
    (so a path about ``clear_m`` wide exists between any two, wider than the 0.4 m robot),
    which makes the field hard but, unlike a dense random field, almost always passable.

    Parameters
    ----------
    rng : int, Generator or None
        Seed.
    n_cylinders, n_boxes : int
        Obstacles to place (fewer if no room is found).
    walls : bool
        Enclose the field: side walls at ``y = +-width_m / 2``, end walls 0.7 m behind the start
        and 0.8 m beyond the target.
    length_m, width_m : float
        Field size, metres.
    clear_m : float
        Minimum free distance between obstacles, and from the start and target.

    Returns
    -------
    World
    """
    g = np.random.default_rng(rng)
    target = (length_m, float(g.uniform(-0.3, 0.3) * width_m / 2))
    placed: list[tuple[float, float, float]] = []  # (x, y, bounding radius)
    cylinders, boxes = [], []
    for kind in ["c"] * n_cylinders + ["b"] * n_boxes:
        for _ in range(50):
            x = float(g.uniform(0.8, length_m - 0.6))
            y = float(g.uniform(-width_m / 2 + 0.3, width_m / 2 - 0.3))
            if kind == "c":
                r = float(g.uniform(0.08, 0.3))
            else:
                sx, sy = float(g.uniform(0.2, 0.6)), float(g.uniform(0.2, 0.6))
                r = float(np.hypot(sx, sy) / 2)
            far = all(np.hypot(x - px, y - py) >= r + pr + clear_m for px, py, pr in placed)
            if far and np.hypot(x, y) >= r + clear_m and \
                    np.hypot(x - target[0], y - target[1]) >= r + clear_m:
                placed.append((x, y, r))
                if kind == "c":
                    cylinders.append(Cylinder((x, y), r, height=float(g.uniform(0.4, 1.0))))
                else:
                    boxes.append(Box((x, y), (sx, sy, float(g.uniform(0.3, 0.8))),
                                     yaw=float(g.uniform(0, np.pi))))
                break
    wall_list: tuple[Wall, ...] = ()
    if walls:
        x0, x1, y1 = -0.7, length_m + 0.8, width_m / 2
        wall_list = (Wall((x0, y1), (x1, y1)), Wall((x0, -y1), (x1, -y1)),
                     Wall((x0, -y1), (x0, y1)), Wall((x1, -y1), (x1, y1)))
    return World(cylinders=tuple(cylinders), boxes=tuple(boxes), walls=wall_list,
                 target=Target(target), robot=RobotSpec())
