"""The rig file: ROS camera_info YAML plus the laser plane, the mount and calibration evidence.

The top-level keys ``image_width``, ``image_height``, ``camera_name``, ``camera_matrix``,
``distortion_model``, ``distortion_coefficients``, ``rectification_matrix`` and
``projection_matrix`` are exactly ROS's camera_info YAML, so ROS tools read the file as it is.
lasercal adds ``format_version``, ``mount``, ``laser_plane``, ``camera_quality`` and
``provenance``; ``docs/rig-file.md`` documents every key.

Reading checks every key's type and the image size (at most :data:`RIG_MAX_SIDE_PX` a side and
:data:`RIG_MAX_PIXELS` in all) before anything is built from the rig; the text is read by
:mod:`lasercal.io.yaml_reader` (no anchors or aliases), and the writer never emits them.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from lasercal.camera import DISTORTION_LENGTHS, Camera
from lasercal.errors import RigFileError
from lasercal.frames import Mount
from lasercal.io.atomic import atomic_path, atomic_write_text
from lasercal.io.yaml_reader import loads_yaml, read_yaml_text
from lasercal.laser_plane import LaserPlane
from lasercal.rig import LASER_COLOR_NAMES, Rig

__all__ = ["RIG_FORMAT_VERSION", "RIG_MAX_PIXELS", "RIG_MAX_SIDE_PX", "dumps_rig",
           "load_laser_rig", "load_rig", "loads_rig", "rig_to_dict", "save_rig",
           "save_rig_opencv"]

RIG_FORMAT_VERSION = 1
RIG_MAX_SIDE_PX = 20_000
# as lasercal.sensing.image_header.ImageLimits: a rig whose frames would all be refused is refused
RIG_MAX_PIXELS = 50_000_000
_COV_ORDER = ["tilt_rad", "baseline_m", "roll_rad"]


def _matrix(data: np.ndarray) -> dict[str, Any]:
    a = np.atleast_2d(np.asarray(data, dtype=float))
    return {"rows": a.shape[0], "cols": a.shape[1], "data": [float(v) for v in a.ravel()]}


def _plain(obj: Any) -> Any:
    """Convert numpy scalars and arrays inside ``obj`` to plain Python for YAML."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    return obj


def rig_to_dict(rig: Rig) -> dict[str, Any]:
    """The rig as the mapping written to YAML.

    Parameters
    ----------
    rig : Rig

    Returns
    -------
    dict
        Plain Python types only (no numpy), in the order the file lists them.
    """
    cam = rig.camera
    P = np.hstack([cam.K, np.zeros((3, 1))])
    out: dict[str, Any] = {
        "format_version": RIG_FORMAT_VERSION,
        "image_width": cam.width,
        "image_height": cam.height,
        "camera_name": cam.name,
        "camera_matrix": _matrix(cam.K),
        "distortion_model": cam.distortion_model,
        "distortion_coefficients": _matrix(cam.dist[None, :]),
        "rectification_matrix": _matrix(np.eye(3)),
        "projection_matrix": _matrix(P),
        "mount": {
            "height_m": float(rig.mount.height_m),
            "x_m": float(rig.mount.x_m),
            "y_m": float(rig.mount.y_m),
            "pitch_deg": math.degrees(rig.mount.pitch_rad),
        },
    }
    if rig.laser is not None:
        lp = rig.laser
        laser: dict[str, Any] = {
            "normal": [float(v) for v in lp.n],
            "offset_m": float(lp.k),
            "tilt_deg": math.degrees(lp.tilt),
            "baseline_m": float(lp.baseline),
            "roll_deg": math.degrees(lp.roll),
        }
        if rig.laser_cov is not None:
            std = np.sqrt(np.clip(np.diag(rig.laser_cov), 0, None))
            laser["std"] = {"tilt_deg": math.degrees(std[0]), "baseline_m": float(std[1]),
                            "roll_deg": math.degrees(std[2])}
            laser["covariance"] = {"order": list(_COV_ORDER), **_matrix(rig.laser_cov)}
        if rig.laser_color is not None:
            laser["color"] = rig.laser_color
        if rig.laser_quality:
            laser["quality"] = _plain(rig.laser_quality)
        out["laser_plane"] = laser
    if rig.valid_region_px is not None:
        out["valid_intrinsics_region"] = [[round(float(u), 2), round(float(v), 2)]
                                          for u, v in rig.valid_region_px]
    if rig.camera_quality:
        out["camera_quality"] = _plain(rig.camera_quality)
    if rig.provenance:
        out["provenance"] = _plain(rig.provenance)
    return out


def dumps_rig(rig: Rig) -> str:
    """The rig file's text.

    Parameters
    ----------
    rig : Rig

    Returns
    -------
    str
        YAML; leaf lists in flow style so matrices stay on one line.
    """
    return yaml.dump(rig_to_dict(rig), Dumper=_NoAliasDumper, sort_keys=False,
                     default_flow_style=None, width=100)


class _NoAliasDumper(yaml.SafeDumper):
    """Writes a value shared in memory out in full each time: rig files hold no aliases."""

    def ignore_aliases(self, data: Any) -> bool:
        return True


def save_rig(path: str | os.PathLike[str], rig: Rig) -> None:
    """Write the rig file atomically (temporary file, then rename).

    Parameters
    ----------
    path : path-like
    rig : Rig
    """
    atomic_write_text(path, dumps_rig(rig))


def load_rig(path: str | os.PathLike[str]) -> Rig:
    """Read and validate a rig file.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    Rig

    Raises
    ------
    RigFileError
        If the file is missing or unreadable, or a key is missing, of the wrong shape or
        non-finite; the message names the file and the key.
    """
    path = Path(path)
    return loads_rig(read_yaml_text(path, error=RigFileError, what="rig file"), source=str(path))


def load_laser_rig(path: str | os.PathLike[str]) -> Rig:
    """Read a rig file that must hold a laser plane (every command that triangulates).

    Parameters
    ----------
    path : path
        A rig file written by ``lasercal calibrate``.

    Returns
    -------
    Rig
        With ``laser`` set.

    Raises
    ------
    RigFileError
        As :func:`load_rig`, and if the rig has no laser plane (a camera-only calibration).
    """
    rig = load_rig(path)
    if rig.laser is None:
        raise RigFileError(f"{path}: the rig has no laser plane (camera only); run lasercal "
                           "calibrate --stripes ... to calibrate the laser first")
    return rig


def loads_rig(text: str, *, source: str = "rig file") -> Rig:
    """Parse and validate rig-file text; ``source`` names it in error messages.

    Parameters
    ----------
    text : str
        YAML text.
    source : str
        What to call the text in error messages (usually its path).

    Returns
    -------
    Rig

    Raises
    ------
    RigFileError
        Naming the source and the key: invalid YAML (with its line), anchors or aliases, a
        missing key, a value of the wrong type, shape or size, or a non-finite number. The
        image size is checked first, before anything per pixel could be allocated.
    """
    y = loads_yaml(text, source=source, error=RigFileError)
    if not isinstance(y, dict):
        raise RigFileError(f"{source}: expected a mapping of rig keys at the top level")
    r = _Reader(y, source)
    width, height = _read_size(r)
    if "format_version" in y:
        r.positive_int("format_version")
    K = r.matrix("camera_matrix", (3, 3))
    dist = r.matrix("distortion_coefficients", None).ravel()
    # ROS's name of OpenCV's fisheye model; any other name is read by the coefficient count
    lens_model = "fisheye" if y.get("distortion_model") == "equidistant" else "pinhole"
    if lens_model == "fisheye" and dist.size != 4:
        raise r.error("distortion_coefficients", f"has {dist.size} values, expected 4 for the "
                                                 "equidistant (fisheye) model")
    if lens_model == "pinhole" and dist.size not in DISTORTION_LENGTHS:
        raise r.error("distortion_coefficients", f"has {dist.size} values, expected 5, 8 or 12")
    name = y.get("camera_name", "camera")
    if not isinstance(name, str | int | float) or isinstance(name, bool):
        raise r.error("camera_name", f"is {name!r}, expected a name")
    try:
        camera = Camera(K=K, dist=dist, width=width, height=height, name=str(name),
                        lens_model=lens_model)
    except ValueError as err:
        raise r.error("camera_matrix", str(err)) from None
    mount = _read_mount(r)
    laser, cov, quality, color = _read_laser(r)
    region = _read_region(r)
    return Rig(camera=camera, laser=laser, mount=mount, laser_cov=cov, laser_color=color,
               camera_quality=r.mapping("camera_quality"), laser_quality=quality,
               valid_region_px=region,
               provenance=r.mapping("provenance"))


def _read_region(r: _Reader) -> np.ndarray | None:
    """``valid_intrinsics_region``: a list of at least 3 ``[u, v]`` pixels, or absent."""
    raw = r.y.get("valid_intrinsics_region")
    if raw is None:
        return None
    if not (isinstance(raw, list) and 3 <= len(raw) <= 10_000
            and all(isinstance(p, list) and len(p) == 2 for p in raw)):
        raise r.error("valid_intrinsics_region", f"is {_short(raw)}, expected a list of 3 or "
                                                 "more [u, v] pixels")
    return r.finite("valid_intrinsics_region", [v for p in raw for v in p]).reshape(-1, 2)


def _read_size(r: _Reader) -> tuple[int, int]:
    """``(width, height)`` within :data:`RIG_MAX_SIDE_PX` a side and :data:`RIG_MAX_PIXELS`."""
    width = r.positive_int("image_width")
    height = r.positive_int("image_height")
    for key, side in (("image_width", width), ("image_height", height)):
        if side > RIG_MAX_SIDE_PX:
            raise r.error(key, f"is {side}, over the limit of {RIG_MAX_SIDE_PX} px")
    if width * height > RIG_MAX_PIXELS:
        raise r.error("image_width", f"x image_height is {width}x{height} = "
                                     f"{width * height / 1e6:.0f} Mpx, over the limit of "
                                     f"{RIG_MAX_PIXELS // 1_000_000} Mpx")
    return width, height


def _read_mount(r: _Reader) -> Mount:
    m = r.y.get("mount")
    if m is None:
        return Mount()
    if not isinstance(m, dict):
        raise r.error("mount", f"is {_short(m)}, expected a mapping")
    sub = _Reader(m, r.source, prefix="mount.")
    return Mount(height_m=sub.number("height_m", 0.25), x_m=sub.number("x_m", 0.0),
                 y_m=sub.number("y_m", 0.0), pitch_rad=math.radians(sub.number("pitch_deg", 0.0)))


def _read_laser(r: _Reader) -> tuple[LaserPlane | None, np.ndarray | None, dict[str, Any],
                                      str | None]:
    lp = r.y.get("laser_plane")
    if lp is None:
        return None, None, {}, None
    if not isinstance(lp, dict):
        raise r.error("laser_plane", f"is {_short(lp)}, expected a mapping")
    sub = _Reader(lp, r.source, prefix="laser_plane.")
    if "normal" in lp:
        n = sub.vector("normal", 3)
        if np.max(np.abs(n)) > 1e150:     # its squared length would overflow
            raise sub.error("normal", f"is {n.tolist()}, too long to normalise")
        if np.linalg.norm(n) < 1e-9:
            raise sub.error("normal", "is zero; a plane needs a non-zero normal")
        plane = LaserPlane(n=n, k=sub.number("offset_m"))
        for key, value, tol in (("tilt_deg", math.degrees(plane.tilt), 1e-4),
                                ("baseline_m", plane.baseline, 1e-6)):
            if key in lp and abs(sub.number(key) - value) > tol:
                raise sub.error(key, f"is {lp[key]} but the normal and offset give {value:.6g}; "
                                     "edit normal/offset_m or delete the derived keys")
    elif "tilt_deg" in lp and "baseline_m" in lp:
        plane = LaserPlane.from_tilt_baseline(math.radians(sub.number("tilt_deg")),
                                              sub.number("baseline_m"),
                                              math.radians(sub.number("roll_deg", 0.0)))
    else:
        raise sub.error("normal", "is missing (give normal and offset_m, "
                                  "or tilt_deg and baseline_m)")
    cov = None
    if "covariance" in lp:
        cov = sub.matrix("covariance", (3, 3))
    color = lp.get("color")
    if color is not None and color not in LASER_COLOR_NAMES:
        raise sub.error("color", f"is {_short(color)}, expected one of "
                                 f"{', '.join(LASER_COLOR_NAMES)}")
    return plane, cov, sub.mapping("quality"), color


class _Reader:
    """Typed access to a YAML mapping whose errors name the file and the dotted key."""

    def __init__(self, y: dict[str, Any], source: str, prefix: str = "") -> None:
        self.y, self.source, self.prefix = y, source, prefix

    def error(self, key: str, problem: str) -> RigFileError:
        return RigFileError(f"{self.source}: {self.prefix}{key} {problem}; "
                            "fix the file or re-run lasercal calibrate")

    def _get(self, key: str) -> Any:
        if key not in self.y:
            raise self.error(key, "is missing")
        return self.y[key]

    def mapping(self, key: str) -> dict[str, Any]:
        """An optional free-form block (quality, provenance); absent or null: empty."""
        v = self.y.get(key)
        if v is None:
            return {}
        if not isinstance(v, dict):
            raise self.error(key, f"is {_short(v)}, expected a mapping")
        return dict(v)

    def positive_int(self, key: str) -> int:
        v = self._get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise self.error(key, f"is {_short(v)}, expected a positive integer")
        return v

    def number(self, key: str, default: float | None = None) -> float:
        if key not in self.y and default is not None:
            return default
        v = self._get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.error(key, f"is {_short(v)}, expected a finite number")
        return float(v)

    def vector(self, key: str, n: int) -> np.ndarray:
        v = self._get(key)
        if not isinstance(v, list) or len(v) != n:
            size = len(v) if isinstance(v, list) else "no"
            raise self.error(key, f"has {size} values, expected {n}")
        return self.finite(key, v)

    def matrix(self, key: str, shape: tuple[int, int] | None) -> np.ndarray:
        m = self._get(key)
        if not isinstance(m, dict) or "data" not in m:
            raise self.error(key, "is not a mapping with rows, cols and data")
        data = m["data"]
        rows, cols = _count(m.get("rows")), _count(m.get("cols"))
        if not isinstance(data, list) or rows is None or cols is None:
            raise self.error(key, "needs positive integer rows and cols and a list of data")
        if shape is not None and (rows, cols) != shape:
            raise self.error(key, f"is {rows}x{cols}, expected {shape[0]}x{shape[1]}")
        if len(data) != rows * cols:
            raise self.error(f"{key}.data", f"has {len(data)} values, expected {rows * cols}")
        return self.finite(f"{key}.data", data).reshape(rows, cols)

    def finite(self, key: str, values: list[Any]) -> np.ndarray:
        """The values as a float array, or the key's error if one is not a finite number."""
        ok = all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        arr = np.array(values, dtype=float) if ok else np.array([np.nan])
        if not ok or not np.all(np.isfinite(arr)):
            raise self.error(key, "has a value that is not a finite number")
        return arr


def _count(value: Any) -> int | None:
    """``value`` if it is a positive integer (not a bool), else None."""
    ok = isinstance(value, int) and not isinstance(value, bool) and value > 0
    return value if ok else None


def _short(value: Any) -> str:
    """``repr`` cut to one short line, for messages about values of any size."""
    text = repr(value).replace("\n", " ")
    return text if len(text) <= 60 else text[:57] + "..."


def save_rig_opencv(path: str | os.PathLike[str], rig: Rig) -> None:
    """Write the rig as OpenCV ``FileStorage`` YAML (``cv2.FileStorage(path, READ)`` reads it).

    Keys: ``image_width``, ``image_height``, ``camera_matrix``, ``distortion_coefficients`` and,
    with a laser, ``laser_plane_normal`` (3x1) and ``laser_plane_offset_m``. A fisheye camera
    adds ``distortion_model: equidistant`` (ROS's name, as in the YAML rig) and
    ``fisheye_model: 1`` (the key of OpenCV's calibration sample): its four coefficients are
    ``cv2.fisheye``'s ``k1..k4``, not ``k1, k2, p1, p2``. A pinhole camera's file has neither key.

    Parameters
    ----------
    path : path-like
        Must end in ``.yaml``, ``.yml`` or ``.xml`` (FileStorage picks the format from it).
    rig : Rig
    """
    import cv2

    path = Path(path)
    if path.suffix.lower() not in (".yaml", ".yml", ".xml"):
        raise RigFileError(f"{path}: OpenCV FileStorage needs a .yaml, .yml or .xml name")
    with atomic_path(path) as tmp:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", rig.camera.width)
        fs.write("image_height", rig.camera.height)
        if rig.camera.lens_model == "fisheye":
            fs.write("distortion_model", rig.camera.distortion_model)
            fs.write("fisheye_model", 1)
        fs.write("camera_matrix", rig.camera.K)
        fs.write("distortion_coefficients", rig.camera.dist.reshape(1, -1))
        if rig.laser is not None:
            fs.write("laser_plane_normal", rig.laser.n.reshape(3, 1))
            fs.write("laser_plane_offset_m", float(rig.laser.k))
        fs.release()
