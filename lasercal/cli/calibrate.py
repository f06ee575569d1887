"""``lasercal calibrate``: camera intrinsics and/or the laser plane, written to a rig file."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

import typer

from lasercal.cli._options import ColorOption, ForceOption, JsonOption, QuietOption

__all__ = ["calibrate"]

_BOARD_HELP = ("Board size as COLSxROWS INNER corners (where four squares meet), not squares: "
               "a board of 10x7 squares is 9x6.")
_KNOWN_HELP = (
    "Hand-measured distances to flat targets square to the optical axis, instead of --stripes. "
    "A CSV manifest (.csv) of your images: header image,distance_m (then optionally "
    "u_min,u_max, or v_min,v_max for a vertical stripe), one row per target: the laser-on "
    "image (relative to the manifest's folder; a laser-off twin NAME-a / NAME_off beside "
    "NAME-b / NAME_on is subtracted), the distance in metres, and the inclusive pixel columns "
    "(rows) where that target is (empty: the whole stripe); an image may appear on several "
    "rows. Or YAML rows typed by hand: 'readings:' a list of the stripe row in each column "
    "(-1: none) with 'distances: {column: mm}' (optional h: baseline mm, image_width, "
    "image_height), or 'points:' a list of (u, v, distance_mm) triples. Fits alpha and d with "
    "intrinsics (-c or --camera), else the image-row model v = v0 + B/z and, with --hfov-deg, "
    "an approximate camera.")


def calibrate(
    checkerboard: Annotated[list[str] | None, typer.Option(
        "--checkerboard", "-c", help="Checkerboard views: a folder, a quoted glob ('imgs/*.png') "
        "or files; repeatable. PNG/JPEG, gray or colour.")] = None,
    board: Annotated[str, typer.Option(help=_BOARD_HELP)] = "9x6",
    square: Annotated[float, typer.Option(min=1e-4, help="Square side in metres.")] = 0.025,
    out: Annotated[Path, typer.Option("--out", "-o", help="Rig file to write.")] = Path("rig.yaml"),
    report: Annotated[Path | None, typer.Option(
        help="Folder for the report: per-view error, residuals and coverage PNGs, "
        "summary.json (and the corner cache); replaced as a whole.")] = None,
    camera: Annotated[Path | None, typer.Option(
        exists=True, dir_okay=False, help="Reuse the intrinsics of this rig file "
        "(laser-only runs).")] = None,
    stripes: Annotated[list[str] | None, typer.Option(
        help="Laser stripe images on the board (folder, glob or files; repeatable): per board "
        "pose one laser-on image showing board and stripe, or twins NAME_on / NAME_off (or "
        "NAME-b / NAME-a): the board found in the laser-off image, the stripe in on minus off.")
    ] = None,
    known_distances: Annotated[Path | None, typer.Option(
        exists=True, dir_okay=False, help=_KNOWN_HELP)] = None,
    hfov_deg: Annotated[float | None, typer.Option(
        min=1.0, max=179.0, help="--known-distances without intrinsics: the camera's "
        "horizontal field of view, degrees. The rig gets an approximate camera (principal "
        "point at the image centre, square pixels, no distortion), flagged camera_approximate "
        "in its provenance: depth is as fitted, lateral positions scale with this angle.")
    ] = None,
    distance_offset: Annotated[str, typer.Option(
        help="--known-distances: offset z0 of the distance origin, metres, z = measured + z0 "
        "(distances taken from the housing's front: z0 > 0). auto: fitted and reported with "
        "its 1-sigma when there are at least 4 distinct distances, else 0.")] = "auto",
    lens: Annotated[str, typer.Option(
        help="Lens model: pinhole (OpenCV's, with --free-k3 / --rational) or fisheye "
        "(OpenCV's fisheye, for wide-angle webcams; ROS distortion_model equidistant).")
    ] = "pinhole",
    fix_aspect: Annotated[bool, typer.Option(
        "--fix-aspect", metavar="", help="Keep fy = fx (square pixels) when the views do not "
        "separate them (the fx/fy warning says when).")] = False,
    board_warp: Annotated[bool, typer.Option(
        "--board-warp", metavar="", help="Fit the board's bend (two parameters, mm, reported "
        "with their sigma; a warning when significant).")] = False,
    detector: Annotated[str, typer.Option(
        help="Corner detector: auto (classic, sector-based where it fails), classic or sb.")
    ] = "auto",
    free_k3: Annotated[bool, typer.Option(
        "--free-k3", metavar="", help="Estimate k3 too (fixed at 0 by default: ordinary lenses "
        "do not determine it).")] = False,
    rational: Annotated[bool, typer.Option(
        "--rational", metavar="",
        help="OpenCV's rational distortion model (k1..k6), for wide lenses.")] = False,
    reject: Annotated[bool, typer.Option(
        "--reject/--no-reject", metavar="",
        help="Drop outlier corners and views (each one reported).")] = True,
    cache: Annotated[bool, typer.Option(
        "--cache/--no-cache", metavar="", help="Cache detected corners (in --report, else in the "
        "user cache folder, ~/.cache/lasercal) so a re-run with other solver options does not "
        "detect again.")] = True,
    mount_height: Annotated[float | None, typer.Option(
        min=0.0, help="Camera height above the floor, metres (measured on the robot; "
        "default 0.25, or the --camera rig's).")] = None,
    mount_x: Annotated[float, typer.Option(
        help="Camera's forward offset from the robot origin, metres.")] = 0.0,
    mount_pitch: Annotated[float, typer.Option(
        help="Camera pitch, degrees, positive looking down.")] = 0.0,
    color: ColorOption = "auto",
    force: ForceOption = False,
    quiet: QuietOption = False,
    json_out: JsonOption = False,
) -> None:
    """Estimate the camera intrinsics (and the laser plane) and write the rig file.

    If the intrinsics are fitted (-c) but the laser part fails, the camera-only rig (and the
    report) is written and the command exits 2 saying why.

    Example: lasercal calibrate -c 'views/*.png' --board 9x6 --square 0.025 -o rig.yaml
    --report report/
    """
    from contextlib import nullcontext

    from lasercal.calib import pipeline as calibration
    from lasercal.calib.board import BoardConfig
    from lasercal.calib.intrinsics import IntrinsicsConfig
    from lasercal.cli._common import emit_json, progress, report_warnings
    from lasercal.errors import ConfigError, InputImageError, LasercalError
    from lasercal.frames import Mount
    from lasercal.io import rigfile
    from lasercal.io.outdir import output_folder

    from lasercal.calib.known_distance import KnownDistanceConfig

    silent = quiet or json_out
    written: list[Path] = []
    if detector not in ("auto", "classic", "sb"):
        raise ConfigError(f"--detector {detector!r}: expected auto, classic or sb")
    if known_distances is not None and checkerboard is None and camera is None \
            and hfov_deg is None:
        raise InputImageError(
            f"{known_distances}: no intrinsics for the rig; give --hfov-deg DEG (the camera's "
            "horizontal field of view, for an approximate camera) or the intrinsics "
            "(--camera rig.yaml or -c VIEWS)")
    if not out.parent.exists():
        raise InputImageError(f"{out}: folder {out.parent} does not exist")
    # the report folder is written aside and moved into place whole; the corner cache in it
    # is carried over into the new one (the run reads and extends it)
    folder = nullcontext(None) if report is None else output_folder(
        report, command="calibrate", force=force,
        keep=[calibration.CORNER_CACHE_NAME] if cache else [])
    with report_warnings(quiet=silent) as messages:
        with folder as report_tmp:
            result = calibration.run_calibration(
                board=calibration.parse_board(board, square), checkerboard=checkerboard,
                camera=camera, stripes=stripes, known_distances=known_distances,
                report=report_tmp, cache="auto" if cache else None,
                # detector is one of auto, classic, sb (checked above); mypy sees a str
                board_config=BoardConfig(detector=detector),  # type: ignore[arg-type]
                intrinsics_config=IntrinsicsConfig(
                    fix_k3=not free_k3, rational=rational, reject_outliers=reject,
                    lens=_lens(lens), fix_aspect=fix_aspect, board_warp=board_warp),
                progress=lambda items, total: progress(items, total=total, quiet=silent,
                                                       label="detecting corners"),
                mount=None if mount_height is None else Mount(
                    height_m=mount_height, x_m=mount_x, pitch_rad=math.radians(mount_pitch)),
                known_config=KnownDistanceConfig(distance_offset=_offset(distance_offset)),
                hfov_deg=hfov_deg, color=color)
            if report is not None and report_tmp is not None:
                written = [report / p.relative_to(report_tmp)
                           for p in calibration.write_report(result, report_tmp)]
        # the rig file last, once its report is in place
        if result.rig is not None:
            rigfile.save_rig(out, result.rig)
    if json_out:
        emit_json({"summary": result.summary, "warnings": messages,
                   "rig": None if result.rig is None else str(out),
                   "report": [str(p) for p in written]})
    elif not quiet:
        _print_summary(result.summary, None if result.rig is None else out, report)
    if result.laser_error is not None:  # the camera part is written; the run still failed
        raise LasercalError(f"camera calibration written to {out}, but the laser calibration "
                            f"failed: {result.laser_error}")


def _offset(text: str) -> float | Literal["auto"]:
    """``--distance-offset``: auto or a finite number of metres."""
    from lasercal.errors import ConfigError

    if text.strip().lower() == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise ConfigError(f"--distance-offset {text!r}: expected auto or a number of metres "
                          "(for example 0.02)")
    return value


def _print_summary(summary: dict[str, Any], out: Path | None, report: Path | None) -> None:
    from rich.table import Table

    from lasercal.cli._common import console

    table = Table(title="lasercal calibrate", show_header=True, header_style="bold")
    table.add_column("figure")
    table.add_column("value", justify="right")
    table.add_column("1-sigma", justify="right")
    for row in _camera_rows(summary.get("camera")) + _laser_rows(summary.get("laser")):
        table.add_row(*row)
    console.print(table)
    if out is not None:
        console.print(f"rig written to {out}")
    if report is not None:
        console.print(f"report in {report}")


def _lens(name: str) -> Literal["pinhole", "fisheye"]:
    from lasercal.errors import ConfigError

    if name == "pinhole":
        return "pinhole"
    if name == "fisheye":
        return "fisheye"
    raise ConfigError(f"--lens: expected pinhole or fisheye, got {name!r}")


def _camera_rows(cam: dict[str, Any] | None) -> list[tuple[str, str, str]]:
    if not cam:
        return []
    if cam.get("reused"):
        return [("intrinsics", "reused from --camera", "")]
    if cam.get("approximate"):
        return [("intrinsics", f"APPROXIMATE: hfov {cam['hfov_deg']:g} deg, f {cam['fx']:.1f} px",
                 "assumed")]
    std = cam["std"]
    rows = [("views used", f"{cam['n_views']} of {cam['n_images']}", ""),
            ("RMS reprojection error", f"{cam['rms_px']:.3f} px", "")]
    for name, value in cam["intrinsics"].items():
        if name == "lens_model":
            rows.append(("lens model", str(value), ""))
            continue
        sigma = f"{std[name]:.3g}" if name in std else "fixed"
        rows.append((name, f"{value:.4f}" if name[0] in "fc" else f"{value:.5f}", sigma))
    unc = cam.get("projection_uncertainty")
    if unc and unc.get("centre_px") is not None:
        rows.append(("projection 1-sigma", f"{unc['centre_px']:.3f} px centre, "
                     f"{unc['worst_observed_px']:.3f} px worst observed", "projection_"
                     "uncertainty.png"))
    if cam.get("board_warp_mm") is not None:
        c, s = cam["board_warp_mm"], cam.get("board_warp_std_mm") or [float("nan")] * 2
        rows.append(("board bend c_x, c_y", f"{c[0]:.3f}, {c[1]:.3f} mm",
                     f"{s[0]:.2g}, {s[1]:.2g}"))
    cv, exp = cam.get("cross_validation_px"), cam.get("cross_validation_expected_px")
    if cv is not None:
        rows.append(("cross-validation (halves)", f"{cv:.3f} px", f"noise predicts {exp:.3f}"))
    worst = max(cam["per_view_rms_px"].items(), key=lambda kv: kv[1])
    rows.append(("worst view", f"{worst[0]} {worst[1]:.3f} px", ""))
    rows += _dropped_rows(cam)
    for s in cam["skipped_images"]:
        rows.append(("skipped image", s["file"], s["reason"]))
    return rows


def _dropped_rows(cam: dict[str, Any]) -> list[tuple[str, str, str]]:
    """A row per dropped view, and one per view with dropped corners (their union)."""
    rows = [("dropped view", d["view"], d["reason"]) for d in cam["dropped"]
            if d["what"] == "view"]
    rounds: dict[str, list[str]] = {}  # a view's corners may go in several rounds of the solve
    for d in cam["dropped"]:
        if d["what"] == "corners":
            rounds.setdefault(d["view"], []).append(d["reason"])
    for view, corners in (cam.get("dropped_corners") or {}).items():
        shown = ", ".join(str(i) for i in corners[:8]) + (" ..." if len(corners) > 8 else "")
        why = rounds.get(view, [""])
        rows.append(("dropped corners", f"{view} ({len(corners)})", f"{shown}: {why[-1]}" + (
            f" (in {len(why)} rounds)" if len(why) > 1 else "")))
    return rows


def _laser_rows(las: dict[str, Any] | None) -> list[tuple[str, str, str]]:
    if not las:
        return []
    std = las.get("std", {})
    rows = []
    for key, label, unit, scale in (
            ("tilt_deg", "tilt", "deg", 1.0), ("baseline_m", "baseline", "mm", 1e3),
            ("roll_deg", "roll", "deg", 1.0), ("v0_px", "v0 (row = v0 + B / z)", "px", 1.0),
            ("b_px_m", "B (row = v0 + B / z)", "px·m", 1.0), ("rms_mm", "rms", "mm", 1.0),
            ("max_mm", "max", "mm", 1.0), ("loo_miss_px", "loo_miss", "px", 1.0)):
        if isinstance(las.get(key), (int, float)):
            sig = std.get(key)
            rows.append((f"laser {label}", f"{las[key] * scale:.3f} {unit}",
                         "" if sig is None else f"{sig * scale:.3g}"))
    rows += _known_rows(las)
    if las.get("laser_color"):
        from lasercal.cli._common import color_text

        rows.append(("laser colour", color_text(las["laser_color"]), ""))
    for file, reason in las.get("skipped", []):
        rows.append(("skipped stripe image", Path(file).name, reason))
    return rows


def _known_rows(las: dict[str, Any]) -> list[tuple[str, str, str]]:
    """The known-distance fit's distance offset and leave-one-out errors."""
    if "offset_rule" not in las:
        return []
    sig = las.get("std", {}).get("offset_m")
    rows = [("distance offset z0", f"{las['offset_m'] * 1e3:.2f} mm",
             f"{sig * 1e3:.3g}" if sig is not None else las["offset_rule"])]
    if las.get("loo_rms_mm") is not None:
        rows.append(("leave-one-out RMS", f"{las['loo_rms_mm']:.2f} mm", ""))
    labels = las.get("labels") or [f"#{i}" for i in range(len(las["loo_mm"]))]
    for label, z_mm, loo in zip(labels, las["distances_mm"], las["loo_mm"], strict=True):
        rows.append((f"leave-one-out {label}", "n/a" if loo is None else f"{loo:+.2f} mm",
                     f"at {z_mm:.0f} mm"))
    return rows
