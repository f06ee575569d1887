"""The output folder of a simulation run: trajectory, events, plot and, optionally, frames."""

from __future__ import annotations

import os
from pathlib import Path

from lasercal.io.atomic import atomic_path, atomic_write_text
from lasercal.sim.loop import SimResult, events_jsonl, trajectory_csv

__all__ = ["write_sim_outputs"]


def write_sim_outputs(out_dir: str | os.PathLike[str], result: SimResult, *,
                  frames: bool = False) -> list[str]:
    """Write ``trajectory.csv``, ``events.jsonl`` and ``trajectory.png`` (each atomically).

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
    atomic_write_text(out / "trajectory.csv", trajectory_csv(result))
    atomic_write_text(out / "events.jsonl", events_jsonl(result))
    fig = Figure(figsize=(8, 5), layout="constrained")
    plot_sim(fig.add_subplot(), result)
    with atomic_path(out / "trajectory.png") as tmp:
        fig.savefig(tmp, dpi=110)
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
        with atomic_path(out / name) as tmp:
            cv2.imwrite(str(tmp), img[..., ::-1])
        names.append(name)
    h, w = images[0].shape[:2]
    with atomic_path(out / "frames.mp4") as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter.fourcc(*"mp4v"), 10.0, (w, h))
        for img in images:
            writer.write(img[..., ::-1])
        writer.release()
    return names + ["frames.mp4"]
