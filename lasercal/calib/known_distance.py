"""Laser calibration without a checkerboard: stripe rows at hand-measured distances.

Hobby rigs calibrate by pointing the camera at a flat target square to the optical axis at a few
measured distances and noting the stripe row in some columns. With the camera's intrinsics the
paper's ``alpha`` and ``d`` (eq 14: ``y = d + z tan a``) follow by least squares on the
undistorted rays. Without intrinsics only the image-row model ``v = v0 + B / z`` can be fitted:
``B = fy d`` (focal length and baseline cannot be separated) and ``v0 = cy + fy tan a`` (the
principal point row and the tilt cannot be separated); with a known baseline ``B / d`` gives
``fy``. Residuals are reported in mm (depth) and px.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from lasercal.camera import Camera
from lasercal.errors import DegenerateGeometryError, InputImageError
from lasercal.io.yaml_reader import load_yaml
from lasercal.laser_plane import LaserPlane

__all__ = [
    "KnownDistanceConfig",
    "KnownDistanceData",
    "KnownDistanceFit",
    "fit_known_distances",
    "load_known_distances",
]


@dataclass(frozen=True)
class KnownDistanceData:
    """Stripe pixels with the measured depth of the surface they lie on.

    ``uv`` (N, 2) pixels (column, row); ``z_m`` (N,) depth along the optical axis, metres;
    ``baseline_m``: the hand-measured laser-camera distance if the file gives one (unsigned);
    ``source``: file name for messages.
    """

    uv: NDArray[np.float64]
    z_m: NDArray[np.float64]
    baseline_m: float | None = None
    image_size: tuple[int, int] | None = None
    source: str = "<data>"


@dataclass(frozen=True)
class KnownDistanceConfig:
    """Tunables of :func:`fit_known_distances`.

    Parameters
    ----------
    objective : {"depth", "pixel"}
        ``depth`` minimises the depth residuals (mm): errors are taken to be in the hand-measured
        distances, which is what a user checks. ``pixel`` minimises the row residuals (px): errors
        are taken to be in the stripe rows; a far point (where 1 px is many mm) then counts little.
    fit_roll : bool
        With intrinsics, also fit the sheet's roll (needs points spread across the columns).
    """

    objective: Literal["depth", "pixel"] = "depth"
    fit_roll: bool = False


@dataclass(frozen=True)
class KnownDistanceFit:
    """Result of :func:`fit_known_distances`.

    ``model``: ``"plane"`` (with intrinsics: ``plane``, ``tilt_rad``, ``baseline_m`` set) or
    ``"image_row"`` (``v0_px``, ``b_px_m`` set: ``v = v0 + B / z``). ``residuals_mm`` (N,):
    predicted minus measured depth from each observed row; ``residuals_px`` (N,): observed minus
    predicted row. ``std``: standard errors of the fitted parameters (from the fit's covariance
    with the residual variance: sampling error only). ``cannot_separate``: what the data cannot
    tell apart. ``quality``: the same as a JSON-able dict. ``cov`` (with intrinsics): 3x3
    covariance of (tilt_rad, baseline_m, roll_rad) as :class:`lasercal.rig.Rig` takes it; the roll
    row and column are zero when the roll is not fitted (it is assumed, not measured, then).
    """

    model: str
    residuals_mm: NDArray[np.float64]
    residuals_px: NDArray[np.float64]
    rms_mm: float
    max_mm: float
    std: dict[str, float]
    plane: LaserPlane | None = None
    tilt_rad: float | None = None
    baseline_m: float | None = None
    v0_px: float | None = None
    b_px_m: float | None = None
    cannot_separate: str = ""
    quality: dict[str, Any] = field(default_factory=dict)
    cov: NDArray[np.float64] | None = None


def _parse_distances(raw: Any, path: str) -> list[tuple[int, float]]:
    if not isinstance(raw, dict) or not raw:
        raise InputImageError(f"{path}: 'distances' must map column -> distance in mm")
    try:
        return [(int(c), float(z)) for c, z in raw.items()]
    except (TypeError, ValueError) as err:
        raise InputImageError(f"{path}: 'distances' must map integer columns to mm ({err})"
                              ) from err


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _from_readings(doc: dict[str, Any], path: str) -> tuple[NDArray, NDArray]:
    """``readings`` (row per column, -1: none) + ``distances`` {column: mm} (laser_range_finder)."""
    raw = doc["readings"]
    if not isinstance(raw, list) or not all(_is_number(r) for r in raw):
        raise InputImageError(f"{path}: 'readings' must be a list of stripe rows (-1: none)")
    readings = np.asarray(raw, dtype=np.float64)
    uv, z = [], []
    for col, z_mm in _parse_distances(doc.get("distances"), path):
        if not 0 <= col < len(readings):
            raise InputImageError(f"{path}: distances: column {col} outside readings "
                                  f"(0..{len(readings) - 1})")
        if readings[col] < 0:
            raise InputImageError(f"{path}: distances: column {col} has no stripe reading (-1); "
                                  "remove it or measure another column")
        uv.append((float(col), float(readings[col])))
        z.append(z_mm * 1e-3)
    return np.array(uv), np.array(z)


def _from_points(doc: dict[str, Any], path: str) -> tuple[NDArray, NDArray]:
    """``points: [[u, v, distance_mm], ...]`` or ``[{u:, v:, distance_mm:}, ...]``."""
    if not isinstance(doc["points"], list):
        raise InputImageError(f"{path}: 'points' must be a list of [u, v, distance_mm]")
    rows = []
    for i, p in enumerate(doc["points"]):
        row = [p.get("u"), p.get("v"), p.get("distance_mm")] if isinstance(p, dict) else p
        if not isinstance(row, list) or len(row) != 3 or not all(_is_number(x) for x in row):
            raise InputImageError(f"{path}: points[{i}]: expected [u, v, distance_mm], got "
                                  f"{str(p)[:60]}")
        rows.append([float(x) for x in row])
    a = np.asarray(rows, dtype=np.float64).reshape(-1, 3)
    return a[:, :2], a[:, 2] * 1e-3


def load_known_distances(path: str | os.PathLike[str]) -> KnownDistanceData:
    """Read a known-distance file.

    Two layouts: laser_range_finder's ``calibrate.yml`` (``readings``: the stripe row in each
    column, -1 where none; ``distances``: ``{column: mm}``; optional ``h``: laser-camera distance
    in mm; ``image_width``/``image_height``), or ``points: [[u, v, distance_mm], ...]`` with an
    optional ``baseline_mm``.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    KnownDistanceData

    Raises
    ------
    InputImageError
        Missing file, bad YAML (or refused: anchors, size, depth), or missing/malformed keys
        (named).
    """
    p = Path(path)
    doc = load_yaml(p, error=InputImageError, what="known-distance file")
    if not isinstance(doc, dict):
        raise InputImageError(f"{p}: expected a mapping with 'readings' + 'distances' or 'points'")
    if "readings" in doc:
        uv, z = _from_readings(doc, str(p))
    elif "points" in doc:
        uv, z = _from_points(doc, str(p))
    else:
        raise InputImageError(f"{p}: no 'readings' + 'distances' or 'points' key; see "
                              "lasercal.calib.known_distance.load_known_distances")
    base = doc.get("h", doc.get("baseline_mm"))
    if base is not None and not _is_number(base):
        raise InputImageError(f"{p}: 'h' / 'baseline_mm' must be a number of mm")
    size = None
    if "image_width" in doc and "image_height" in doc:
        w, h = doc["image_width"], doc["image_height"]
        if not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in (w, h)):
            raise InputImageError(f"{p}: image_width and image_height must be positive integers")
        size = (w, h)
    return KnownDistanceData(uv=uv, z_m=z, baseline_m=None if base is None else float(base) * 1e-3,
                             image_size=size, source=str(p))


def _as_data(path_or_data: str | os.PathLike[str] | KnownDistanceData) -> KnownDistanceData:
    data = path_or_data if isinstance(path_or_data, KnownDistanceData) else load_known_distances(
        path_or_data)
    if data.uv.shape != (len(data.z_m), 2) or not np.all(np.isfinite(data.uv)):
        raise InputImageError(f"{data.source}: expected one finite (u, v) per distance")
    if np.any(data.z_m <= 0) or not np.all(np.isfinite(data.z_m)):
        raise InputImageError(f"{data.source}: distances must be positive")
    if len(data.z_m) < 3:
        raise InputImageError(f"{data.source}: {len(data.z_m)} measured distances; need at least "
                              "3 (2 parameters and one check), better 5 or more")
    if np.ptp(1.0 / data.z_m) < 0.05 * np.max(1.0 / data.z_m):
        raise DegenerateGeometryError(
            f"{data.source}: the distances {np.round(data.z_m * 1e3).tolist()} mm are too alike "
            "to separate the horizon row from the baseline; measure near and far targets")
    return data


def _cov_std(sol: Any, names: list[str], n: int) -> tuple[NDArray[np.float64], dict[str, float]]:
    dof = max(n - len(names), 1)
    s2 = 2 * sol.cost / dof
    cov = np.linalg.pinv(sol.jac.T @ sol.jac) * s2
    return cov, {k: float(np.sqrt(max(cov[i, i], 0.0))) for i, k in enumerate(names)}


def _fit_image_row(data: KnownDistanceData, config: KnownDistanceConfig) -> KnownDistanceFit:
    v, z = data.uv[:, 1], data.z_m
    A = np.column_stack([np.ones_like(z), 1.0 / z])
    x0 = np.linalg.lstsq(A, v, rcond=None)[0]
    if config.objective == "depth":
        def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return x[1] / (v - x[0]) - z
    else:
        def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return v - (x[0] + x[1] / z)
    sol = least_squares(fun, x0, method="lm")
    v0, b = (float(t) for t in sol.x)
    _, std = _cov_std(sol, ["v0_px", "b_px_m"], len(z))
    with np.errstate(divide="ignore"):
        res_mm = (b / (v - v0) - z) * 1e3
    res_px = v - (v0 + b / z)
    msg = ("without intrinsics: B = fy * d, so the focal length and the baseline cannot be "
           "separated; v0 = cy + fy * tan(alpha), so the principal-point row and the tilt cannot "
           "be separated; the sheet's roll is not modelled")
    extra: dict[str, Any] = {"laser_side": "above camera (d < 0)" if b < 0 else
                             "below camera (d > 0)"}
    if data.baseline_m:
        extra["fy_px_if_baseline"] = abs(b) / data.baseline_m
    return _finish("image_row", res_mm, res_px, std, msg, data, config,
                   v0_px=v0, b_px_m=b, extra=extra)


def _plane(x: NDArray[np.float64]) -> LaserPlane:
    return LaserPlane.from_tilt_baseline(float(x[0]), float(x[1]), float(x[2]) if len(x) > 2
                                         else 0.0)


def _fit_plane(data: KnownDistanceData, camera: Camera, config: KnownDistanceConfig
               ) -> KnownDistanceFit:
    rays = camera.rays(data.uv)
    z = data.z_m
    # start: alpha = 0 image-row fit in normalised rows, y~ = tan a + d / z
    a0, d0 = np.linalg.lstsq(np.column_stack([np.ones_like(z), 1 / z]), rays[:, 1], rcond=None)[0]
    x0 = np.array([np.arctan(a0), d0] + ([0.0] if config.fit_roll else []))

    def fun(x: NDArray[np.float64]) -> NDArray[np.float64]:
        pl = _plane(x)
        if config.objective == "depth":
            return pl.k / (rays @ pl.n) - z
        y_pred = (pl.k / z - pl.n[2] - pl.n[0] * rays[:, 0]) / pl.n[1]
        return camera.fy * (rays[:, 1] - y_pred)

    sol = least_squares(fun, x0, method="lm")
    names = ["tilt_rad", "baseline_m"] + (["roll_rad"] if config.fit_roll else [])
    cov_x, std = _cov_std(sol, names, len(z))
    cov = np.zeros((3, 3))
    cov[: len(names), : len(names)] = cov_x
    pl = _plane(sol.x)
    with np.errstate(divide="ignore"):
        res_mm = (pl.k / (rays @ pl.n) - z) * 1e3
    y_pred = (pl.k / z - pl.n[2] - pl.n[0] * rays[:, 0]) / pl.n[1]
    res_px = camera.fy * (rays[:, 1] - y_pred)
    msg = "" if config.fit_roll else "the sheet's roll is fixed at 0 (fit_roll=False)"
    return _finish("plane", res_mm, res_px, std, msg, data, config, plane=pl,
                   tilt_rad=pl.tilt, baseline_m=pl.baseline, cov=cov)


def _finish(model: str, res_mm: NDArray[np.float64], res_px: NDArray[np.float64],
            std: dict[str, float], msg: str, data: KnownDistanceData,
            config: KnownDistanceConfig, *, extra: dict[str, Any] | None = None,
            **params: Any) -> KnownDistanceFit:
    ok = np.isfinite(res_mm)
    rms = float(np.sqrt(np.mean(res_mm[ok] ** 2))) if ok.any() else float("inf")
    mx = float(np.max(np.abs(res_mm[ok]))) if ok.any() else float("inf")
    quality: dict[str, Any] = {
        "model": model, "objective": config.objective, "n_points": len(res_mm),
        "rms_mm": rms, "max_mm": mx,
        "residuals_mm": [float(r) for r in res_mm], "residuals_px": [float(r) for r in res_px],
        "distances_mm": [float(z * 1e3) for z in data.z_m],
        "std": std, "cannot_separate": msg, "source": data.source,
    }
    for k, val in params.items():
        if isinstance(val, float):
            quality[k] = val
    if params.get("tilt_rad") is not None:
        quality["tilt_deg"] = float(np.rad2deg(params["tilt_rad"]))
    quality.update(extra or {})
    return KnownDistanceFit(model=model, residuals_mm=res_mm, residuals_px=res_px, rms_mm=rms,
                            max_mm=mx, std=std, cannot_separate=msg, quality=quality, **params)


def fit_known_distances(
    path_or_data: str | os.PathLike[str] | KnownDistanceData,
    camera: Camera | None = None,
    *,
    config: KnownDistanceConfig = KnownDistanceConfig(),  # noqa: B008 (frozen, immutable)
) -> KnownDistanceFit:
    """Fit the laser from stripe rows at hand-measured distances (no checkerboard).

    With ``camera``: the paper's ``alpha`` and ``d`` (and optionally the roll) by least squares on
    the undistorted rays: the predicted depth of each stripe pixel is ``k / (n . r)`` (corrected
    eq 16-18). Without: the image-row model ``v = v0 + B / z`` (``B = fy d``,
    ``v0 = cy + fy tan alpha``), which cannot separate focal length from baseline nor the
    principal point from the tilt. Far points need care: there 1 px of row is many mm of depth.

    Parameters
    ----------
    path_or_data : path-like or KnownDistanceData
        See :func:`load_known_distances`.
    camera : Camera or None
    config : KnownDistanceConfig

    Returns
    -------
    KnownDistanceFit

    Raises
    ------
    InputImageError
        Unreadable file or fewer than 3 distances.
    DegenerateGeometryError
        Distances too alike to separate the two parameters.

    Notes
    -----
    Paper eq 14 (``y = d + z tan alpha``) and eq 15-18 with the errata of ``docs/paper-errata.md``.

    Examples
    --------
    >>> uv = np.array([[160.0, 119.5 + 300 * 0.05 / z] for z in (0.3, 0.5, 1.0, 2.0)])
    >>> data = KnownDistanceData(uv=uv, z_m=np.array([0.3, 0.5, 1.0, 2.0]))
    >>> fit = fit_known_distances(data)
    >>> round(fit.v0_px, 6), round(fit.b_px_m, 6)
    (119.5, 15.0)
    """
    data = _as_data(path_or_data)
    if camera is None:
        return _fit_image_row(data, config)
    return _fit_plane(data, camera, config)

