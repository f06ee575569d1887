"""A simulation run's outputs: its trajectory, events and summary as text, and its folder."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from lasercal.sim.loop import SimResult

__all__ = ["events_jsonl", "sim_summary", "trajectory_csv", "write_sim_outputs"]


def write_sim_outputs(out_dir: str | os.PathLike[str], result: SimResult, *,
                  frames: bool = False) -> list[str]:
    """Write ``trajectory.csv``, ``events.jsonl`` and ``trajectory.png`` into a folder.

    Files are written in place: for a folder that is replaced as a whole or not at all (what
    ``lasercal simulate`` does), pass the folder :func:`lasercal.io.outdir.output_folder`
    yields.

    Parameters
    ----------
    out_dir : path-like
        Created if missing.
    result : SimResult
    frames : bool
        Also ``frames/frame_NNNNN.png`` and ``frames.mp4`` from ``result.frames`` (kept when
        ``SimConfig.keep_frames`` > 0).

    Returns
    -------
    list of str
        The files written, relative to ``out_dir``.
    """
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from lasercal.plots.nav import plot_sim

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "trajectory.csv").write_text(trajectory_csv(result), encoding="utf-8")
    (out / "events.jsonl").write_text(events_jsonl(result), encoding="utf-8")
    fig = Figure(figsize=(8, 5), layout="constrained")
    plot_sim(fig.add_subplot(), result)
    fig.savefig(out / "trajectory.png", dpi=110)
    files = ["trajectory.csv", "events.jsonl", "trajectory.png"]
    if frames:
        files += _write_frames(out, result.frames)
    return files


def _write_frames(out: Path, images: tuple) -> list[str]:
    import cv2

    if not images:
        return []
    (out / "frames").mkdir(exist_ok=True)
    names = []
    for i, img in enumerate(images):
        name = f"frames/frame_{i:05d}.png"
        if not cv2.imwrite(str(out / name), img[..., ::-1]):
            raise OSError(f"{out / name}: cannot write the image")
        names.append(name)
    h, w = images[0].shape[:2]
    writer = cv2.VideoWriter(str(out / "frames.mp4"), cv2.VideoWriter.fourcc(*"mp4v"), 10.0,
                             (w, h))
    for img in images:
        writer.write(img[..., ::-1])
    writer.release()
    return names + ["frames.mp4"]


def trajectory_csv(result: SimResult) -> str:
    """``trajectory.csv`` of a run: the true and dead-reckoned pose and the command per state.

    Parameters
    ----------
    result : SimResult

    Returns
    -------
    str
        Columns ``t,x,y,theta,odom_x,odom_y,odom_theta,omega_l,omega_r,decision`` (the command
        and decision that led to the state; empty on the first row).
    """
    rows = ["t,x,y,theta,odom_x,odom_y,odom_theta,omega_l,omega_r,decision"]
    for i in range(len(result.t)):
        p, o = result.poses[i], result.odom[i]
        tail = ",,," if i == 0 else (f",{result.commands[i - 1, 0]:.4f},"
                                     f"{result.commands[i - 1, 1]:.4f},{result.decisions[i - 1]}")
        rows.append(f"{result.t[i]:.4f},{p[0]:.5f},{p[1]:.5f},{p[2]:.5f},{o[0]:.5f},{o[1]:.5f},"
                    f"{o[2]:.5f}" + tail)
    return "\n".join(rows) + "\n"


def events_jsonl(result: SimResult) -> str:
    """``events.jsonl`` of a run: one JSON object per event, in time order.

    Parameters
    ----------
    result : SimResult

    Returns
    -------
    str
    """
    return "".join(json.dumps(e.as_dict()) + "\n" for e in result.events)


def sim_summary(result: SimResult) -> dict[str, Any]:
    """JSON-able summary of a run: outcome, time, path length, stages.

    Parameters
    ----------
    result : SimResult

    Returns
    -------
    dict
    """
    return {"outcome": result.outcome, "time_s": round(result.time_s, 3),
            "path_length_m": round(result.path_length_m, 3),
            "straight_line_m": round(result.straight_line_m, 3)
            if np.isfinite(result.straight_line_m) else None,
            "stages": result.stages(), "n_steps": int(len(result.decisions)),
            "final_pose": [round(float(v), 4) for v in result.poses[-1]]}
