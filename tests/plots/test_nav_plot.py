"""The simulation plot names what the robot did as the event log does."""

from dataclasses import replace

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from lasercal.io.worldfile import load_world  # noqa: E402
from lasercal.plots.nav import plot_sim  # noqa: E402
from lasercal.sim.loop import SimConfig, simulate  # noqa: E402
from lasercal.sim.worlds import world_path  # noqa: E402


def test_the_legend_names_the_stages_of_the_event_log_and_sits_beside_the_axes():
    res = simulate(load_world(world_path("paper_fig11")),
                   config=replace(SimConfig(sensor="truth"), time_limit_s=12))
    stages = set(res.stages())
    assert {"avoid_left", "avoid_right"} & stages          # the world makes the robot detour
    fig, ax = plt.subplots()
    plot_sim(ax, res)
    labels = {t.get_text() for t in ax.get_legend().get_texts()}
    assert stages <= labels and not {"turn_left", "turn_right"} & labels
    # the two sides of a detour are told apart by colour, as turn_left / turn_right are
    colour = {line.get_label(): line.get_color() for line in ax.get_lines()}
    sides = [colour[s] for s in ("avoid_left", "avoid_right") if s in colour]
    assert len(set(sides)) == len(sides) and "0.3" not in sides
    fig.canvas.draw()
    legend = ax.get_legend().get_window_extent()
    assert legend.x0 >= ax.get_window_extent().x1           # outside: it covers no label
    plt.close(fig)
