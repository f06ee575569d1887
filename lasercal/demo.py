"""The demo: calibrate, reconstruct and navigate on the bundled ``calib_data/``, against truth.

``calib_data/`` is rendered by lasercal itself (``lasercal render calib_data/spec.yaml``), so every
figure the demo prints can be compared with the truth it was rendered from. The demo is the
README's first command; it shows the whole pipeline in under a minute.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lasercal.calib import pipeline as calibration
from lasercal.errors import InputImageError
from lasercal.io import rigfile, worldfile
from lasercal.io.outdir import output_folder
from lasercal.io.poses import read_poses
from lasercal.rig import Rig
from lasercal.scene import Checkerboard
from lasercal.sensing import reconstruct
from lasercal.sim import datasets, worlds
from lasercal.sim import loop as sim
from lasercal.sim import outputs as simfiles

__all__ = ["DemoResult", "bundled_data", "match_depth_errors", "run_demo"]


@dataclass(frozen=True)
class DemoResult:
    """The demo's figures and where it wrote its outputs.

    Attributes
    ----------
    rows : list of (stage, figure, value, truth or target)
        What the CLI prints as a table.
    out_dir : Path
    files : dict of str to Path
        The main outputs by name (rig, calibration report, reconstruction, simulation).
    summary : dict
        JSON-able figures.
    """

    rows: list[tuple[str, str, str, str]]
    out_dir: Path
    files: dict[str, Path] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)


def bundled_data() -> Path:
    """The ``calib_data/`` folder of a source checkout.

    Returns
    -------
    Path

    Raises
    ------
    InputImageError
        If lasercal was installed without its checkout (the data are not packaged).
    """
    path = Path(__file__).resolve().parents[1] / "calib_data"
    if not (path / "spec.yaml").is_file():
        raise InputImageError(f"{path}: the bundled calib_data/ is not there; pass the data "
                              "folder explicitly (lasercal demo DATA_DIR)")
    return path


def match_depth_errors(p_cam: NDArray[np.float64], uv: NDArray[np.float64],
                       frame: NDArray[np.integer], truth: dict[str, Any]
                       ) -> NDArray[np.float64]:
    """Relative depth error of reconstructed points against the renderer's stripe truth.

    A point is matched to the true stripe centre of the same frame and image column whose row
    is nearest; matches more than 2 px apart (a stripe the detector split differently) are
    left out, so the figure measures triangulation and calibration, not detection outliers.

    Parameters
    ----------
    p_cam : (N, 3) float array, metres, frame C
    uv : (N, 2) float array, pixels (integer columns)
    frame : (N,) int array
    truth : dict
        :func:`lasercal.sim.datasets.load_dataset_truth` of a sequence folder.

    Returns
    -------
    (M,) float array
        ``(z - z_true) / z_true`` of the matched points.
    """
    t_uv, t_p, t_f = truth["stripe_uv"], truth["stripe_p_cam"], truth["stripe_frame"]
    W = int(truth["camera"]["width"])
    key_t = t_f.astype(np.int64) * W + np.round(t_uv[:, 0]).astype(np.int64)
    order = np.argsort(key_t, kind="stable")
    key_sorted = key_t[order]
    key = frame.astype(np.int64) * W + np.round(uv[:, 0]).astype(np.int64)
    lo = np.searchsorted(key_sorted, key, side="left")
    hi = np.searchsorted(key_sorted, key, side="right")
    # A column holds at most a few true crossings: try each slot, keep the nearest row.
    best_j = np.full(len(key), -1)
    best_dv = np.full(len(key), np.inf)
    for k in range(int(np.max(hi - lo, initial=0))):
        has = lo + k < hi
        j = order[np.minimum(lo + k, len(order) - 1)]
        dv = np.where(has, np.abs(t_uv[j, 1] - uv[:, 1]), np.inf)
        closer = dv < best_dv
        best_j[closer], best_dv[closer] = j[closer], dv[closer]
    ok = best_dv <= 2.0
    j = best_j[ok]
    return (p_cam[ok, 2] - t_p[j, 2]) / t_p[j, 2]


def run_demo(data_dir: str | os.PathLike[str] | None, out_dir: str | os.PathLike[str], *,
             progress: Callable[..., Any] | None = None, force: bool = False) -> DemoResult:
    """Calibrate camera and laser, reconstruct the sequence and run the paper's world.

    Parameters
    ----------
    data_dir : path-like or None
        A folder laid out like ``calib_data/`` (``checkerboard/``, ``stripes/``, ``sequence/``
        and ``rig.yaml``, the truth); None for the bundled one.
    out_dir : path-like
        ``rig.yaml``, ``calibration/``, ``reconstruct/``, ``simulate/``: written aside and moved
        into place as one folder when every stage has succeeded
        (:func:`lasercal.io.outdir.output_folder`; the corner cache is carried over).
    progress : callable, optional
        ``progress(items, total=, label=)`` wrapping long loops (the CLI's progress bar).
    force : bool
        Replace ``out_dir`` even if it is a non-empty folder lasercal did not write.

    Returns
    -------
    DemoResult

    Raises
    ------
    LasercalError
        If the data are missing or a stage fails.
    """
    data = Path(data_dir) if data_dir is not None else bundled_data()
    out = Path(out_dir)
    truth = rigfile.load_rig(data / "rig.yaml")
    board = _board_of(data)
    rows: list[tuple[str, str, str, str]] = []
    summary: dict[str, Any] = {}
    cache = f"calibration/{calibration.CORNER_CACHE_NAME}"
    with output_folder(out, command="demo", force=force, keep=[cache]) as tmp:
        rig, cal_rows, summary["calibration"] = _calibrate(data, tmp, board, truth)
        rows += cal_rows
        rec_rows, summary["reconstruction"] = _reconstruct(data, tmp, rig, progress)
        rows += rec_rows
        nav_rows, summary["navigation"] = _navigate(tmp)
        rows += nav_rows
    files = {"rig": out / "rig.yaml", "calibration": out / "calibration",
             "reconstruct": out / "reconstruct", "simulate": out / "simulate"}
    return DemoResult(rows=rows, out_dir=out, files=files, summary=summary)


def _board_of(data: Path) -> Checkerboard:
    b = datasets.load_dataset_truth(data / "checkerboard")["board"]
    return Checkerboard(cols=b["cols"], rows=b["rows"], square_m=b["square_m"],
                        margin_m=b["margin_m"])


def _calibrate(data: Path, out: Path, board: Checkerboard, truth: Rig
               ) -> tuple[Rig, list[tuple[str, str, str, str]], dict[str, Any]]:
    # The mount is measured with a tape on the robot, not calibrated from images.
    run = calibration.run_calibration(board=board, checkerboard=data / "checkerboard",
                          stripes=data / "stripes", report=out / "calibration",
                          mount=truth.mount, rng=0)
    calibration.write_report(run, out / "calibration")
    rig = run.rig
    if rig is None or rig.laser is None or truth.laser is None:
        raise InputImageError(f"{data}: the demo needs checkerboard/, stripes/ and a rig.yaml "
                              "truth with a laser plane")
    rigfile.save_rig(out / "rig.yaml", rig)
    cam, tcam = rig.camera, truth.camera
    plane, tplane = rig.laser, truth.laser
    figures = {
        "rms_px": float(run.summary["camera"]["rms_px"]),
        "fx_err_pct": 100 * (cam.fx - tcam.fx) / tcam.fx,
        "fy_err_pct": 100 * (cam.fy - tcam.fy) / tcam.fy,
        "cx_err_px": cam.cx - tcam.cx,
        "cy_err_px": cam.cy - tcam.cy,
        "tilt_err_deg": math.degrees(plane.tilt - tplane.tilt),
        "baseline_err_mm": 1e3 * (plane.baseline - tplane.baseline),
        "roll_err_deg": math.degrees(plane.roll - tplane.roll),
        "normal_err_deg": math.degrees(math.acos(min(1.0, abs(float(plane.n @ tplane.n))))),
        "loo_miss_px": run.summary["laser"].get("loo_miss_px"),
    }
    rows = [
        ("calibrate", "reprojection RMS", f"{figures['rms_px']:.3f} px", "renderer noise"),
        ("calibrate", "fx, fy error", f"{figures['fx_err_pct']:+.3f} %, "
                                      f"{figures['fy_err_pct']:+.3f} %", "target |e| < 0.2 %"),
        ("calibrate", "cx, cy error",
         f"{figures['cx_err_px']:+.2f}, {figures['cy_err_px']:+.2f} px", "target |e| < 1 px"),
        ("calibrate", "laser tilt, baseline, roll",
         f"{math.degrees(plane.tilt):.3f} deg, {1e3 * plane.baseline:.2f} mm, "
         f"{math.degrees(plane.roll):.3f} deg",
         f"truth {math.degrees(tplane.tilt):.3f}, {1e3 * tplane.baseline:.2f}, "
         f"{math.degrees(tplane.roll):.3f}"),
        ("calibrate", "laser normal error", f"{figures['normal_err_deg']:.4f} deg", "truth 0"),
    ]
    if isinstance(figures["loo_miss_px"], int | float):
        rows.append(("calibrate", "leave-one-pose-out miss", f"{figures['loo_miss_px']:.3f} px",
                     "no truth needed"))
    return rig, rows, figures


def _reconstruct(data: Path, out: Path, rig: Rig, progress: Callable[..., Any] | None
                 ) -> tuple[list[tuple[str, str, str, str]], dict[str, Any]]:
    seq = data / "sequence"
    files = sorted(seq.glob("frame_*.png"))
    frames = reconstruct.iter_frames(files)
    if progress is not None:
        frames = progress(frames, total=len(files), label="reconstruct")
    rec = reconstruct.reconstruct(frames, rig, poses=read_poses(seq / "poses.csv"))
    reconstruct.write_reconstruction(out / "reconstruct", rec)
    err = np.abs(match_depth_errors(rec.p_cam, rec.uv, rec.frame, datasets.load_dataset_truth(seq)))
    s = rec.summary()
    figures = {"frames": s["frames"], "points": s["points"], "obstacles": s["obstacles"],
               "matched_points": int(err.size),
               "median_depth_err_pct": float(100 * np.median(err)) if err.size else None,
               "p95_depth_err_pct": float(100 * np.percentile(err, 95)) if err.size else None,
               "mean_time_ms": s["mean_time_ms"]}
    rows = [("reconstruct", "frames, points, obstacles",
             f"{s['frames']}, {s['points']}, {s['obstacles']}", f"{len(files)} frames")]
    if err.size:
        rows.append(("reconstruct", "depth error median / 95th pct (calibrated rig)",
                     f"{figures['median_depth_err_pct']:.2f} % / "
                     f"{figures['p95_depth_err_pct']:.2f} %",
                     "truth: rendered depth"))
    return rows, figures


def _navigate(out: Path) -> tuple[list[tuple[str, str, str, str]], dict[str, Any]]:
    world = worldfile.load_world(worlds.world_path("paper_fig11"))
    result = sim.simulate(world)
    simfiles.write_sim_outputs(out / "simulate", result)
    figures = {"outcome": result.outcome, "time_s": result.time_s,
               "path_length_m": result.path_length_m, "stages": result.stages()}
    rows = [("simulate", "paper's world (Fig. 11)", result.outcome, "reached, no collision"),
            ("simulate", "stages", " -> ".join(result.stages()) or "-",
             "turn left, turn right, pass, target"),
            ("simulate", "time, path", f"{result.time_s:.1f} s, {result.path_length_m:.2f} m",
             f"straight line {result.straight_line_m:.2f} m")]
    return rows, figures
