"""Point-cloud files and the fused map: the one module that uses open3d.

``points.ply`` (every stripe point of every frame, camera frame, with its pixel, frame index and
depth standard deviation) is written directly with numpy as ``binary_little_endian`` PLY, so its
vertex properties are exactly ``x, y, z, u, v, frame, sigma_z``. The fused map (world frame) is
down-sampled on a voxel grid and cleaned of isolated points with open3d's statistical outlier
removal, then written as PLY and PCD. Every file is written atomically
(:func:`lasercal.io.atomic.atomic_path`): an interrupted run leaves no half-written file.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.errors import ConfigError
from lasercal.io.atomic import atomic_path

__all__ = ["POINT_MAX_ABS_M", "FusionConfig", "fuse_points", "read_points_ply",
           "write_point_cloud", "write_points_ply"]

POINT_MAX_ABS_M = 1e6
_MAX_VOXELS = 2**31 - 1     # open3d indexes voxels with 32-bit integers

_PLY_FIELDS = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("u", "<f4"), ("v", "<f4"),
               ("frame", "<i4"), ("sigma_z", "<f4")]
_PLY_TYPES = {"<f4": "float", "<i4": "int", "<f8": "double"}
_EMPTY_PCD = ("VERSION 0.7\nFIELDS x y z\nSIZE 8 8 8\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 0\n"
              "HEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA ascii\n")
_EMPTY_PLY = ("ply\nformat ascii 1.0\nelement vertex 0\nproperty double x\n"
              "property double y\nproperty double z\nend_header\n")


@dataclass(frozen=True)
class FusionConfig:
    """Tunables of the fused map.

    Attributes
    ----------
    voxel_m : float
        Voxel size of the down-sampling, metres (0: none).
    nb_neighbors : int
        Neighbours for the statistical outlier removal (0: none).
    std_ratio : float
        A point is an outlier when its mean neighbour distance exceeds the global mean by this
        many standard deviations.
    """

    voxel_m: float = 0.01
    nb_neighbors: int = 20
    std_ratio: float = 2.0

    def __post_init__(self) -> None:
        if self.voxel_m < 0 or self.nb_neighbors < 0 or self.std_ratio <= 0:
            raise ConfigError(f"FusionConfig: want voxel_m >= 0, nb_neighbors >= 0, "
                             f"std_ratio > 0, got {self}")


def write_points_ply(path: str | os.PathLike[str], p_cam: ArrayLike, uv: ArrayLike,
                     frame: ArrayLike, sigma_z: ArrayLike) -> None:
    """Write stripe points as a binary little-endian PLY with their pixels and sigma_z.

    Parameters
    ----------
    path : path-like
        Output file (written atomically).
    p_cam : (N, 3) float array, metres, frame C
    uv : (N, 2) float array, pixels
    frame : (N,) int array
        Frame index of each point.
    sigma_z : (N,) float array, metres

    Raises
    ------
    ValueError
        On mismatched lengths.
    """
    p = np.asarray(p_cam, dtype=np.float64).reshape(-1, 3)
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    fr = np.asarray(frame).ravel()
    sz = np.asarray(sigma_z, dtype=np.float64).ravel()
    if not (len(p) == len(uv) == len(fr) == len(sz)):
        raise ConfigError(f"write_points_ply: lengths differ: p_cam {len(p)}, uv {len(uv)}, "
                         f"frame {len(fr)}, sigma_z {len(sz)}")
    rec = np.empty(len(p), dtype=_PLY_FIELDS)
    rec["x"], rec["y"], rec["z"] = p[:, 0], p[:, 1], p[:, 2]
    rec["u"], rec["v"] = uv[:, 0], uv[:, 1]
    rec["frame"], rec["sigma_z"] = fr, sz
    header = ["ply", "format binary_little_endian 1.0", "comment lasercal stripe points, frame C",
              f"element vertex {len(p)}"]
    header += [f"property {_PLY_TYPES[t]} {name}" for name, t in _PLY_FIELDS]
    header.append("end_header")
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(rec.tobytes())


def read_points_ply(path: str | os.PathLike[str]) -> NDArray[np.void]:
    """Read a PLY written by :func:`write_points_ply` back as a structured array.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    (N,) structured array with fields ``x, y, z, u, v, frame, sigma_z``

    Raises
    ------
    ValueError
        If the file is not such a PLY.
    """
    data = Path(path).read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply") or end < 0:
        raise ConfigError(f"{path}: not a PLY file")
    header = data[:end].decode("ascii").splitlines()
    if "format binary_little_endian 1.0" not in header:
        raise ConfigError(f"{path}: expected binary_little_endian PLY")
    n = next(int(h.split()[2]) for h in header if h.startswith("element vertex"))
    return np.frombuffer(data, dtype=_PLY_FIELDS, count=n, offset=end + len(b"end_header\n"))


def fuse_points(points: ArrayLike, *, config: FusionConfig | None = None) -> NDArray[np.float64]:
    """Voxel down-sampling and statistical outlier removal of a world-frame cloud (open3d).

    Parameters
    ----------
    points : (N, 3) float array, metres
    config : FusionConfig, optional

    Returns
    -------
    (M, 3) float array
        The cleaned cloud, ``M <= N``; rows with a non-finite coordinate are dropped.

    Raises
    ------
    ConfigError
        If a point lies beyond :data:`POINT_MAX_ABS_M` of the origin, or the cloud spans more
        voxels a side than open3d's voxel grid can index.
    """
    import open3d as o3d

    cfg = FusionConfig() if config is None else config
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return p
    _check_extent(p, cfg.voxel_m)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    if cfg.voxel_m > 0:
        cloud = cloud.voxel_down_sample(cfg.voxel_m)
    if cfg.nb_neighbors > 0 and len(cloud.points) > cfg.nb_neighbors:
        cloud, _ = cloud.remove_statistical_outlier(nb_neighbors=cfg.nb_neighbors,
                                                    std_ratio=cfg.std_ratio)
    return np.asarray(cloud.points, dtype=np.float64)


def _check_extent(p: NDArray[np.float64], voxel_m: float) -> None:
    """Refuse absurd clouds here, before open3d fails on them with a bare RuntimeError."""
    far = float(np.max(np.abs(p)))
    if far > POINT_MAX_ABS_M:
        raise ConfigError(f"fuse_points: a point lies {far:.3g} m from the origin, beyond the "
                          f"limit of {POINT_MAX_ABS_M:g} m; check the poses' units")
    span = float(np.max(np.ptp(p, axis=0)))
    if voxel_m > 0 and span / voxel_m + 1 >= _MAX_VOXELS:   # open3d pads half a voxel a side
        raise ConfigError(f"fuse_points: the cloud spans {span:.3g} m, {span / voxel_m:.3g} "
                          f"voxels of {voxel_m:g} m; over open3d's limit of {_MAX_VOXELS}; "
                          "use a larger voxel_m")


def write_point_cloud(path: str | os.PathLike[str], points: ArrayLike) -> None:
    """Write an (N, 3) cloud as PLY or PCD (by the suffix) with open3d, atomically.

    Parameters
    ----------
    path : path-like
        ``.ply`` or ``.pcd``.
    points : (N, 3) float array, metres

    Raises
    ------
    ValueError
        For another suffix.
    OSError
        If open3d fails to write.
    """
    import open3d as o3d

    path = Path(path)
    if path.suffix not in (".ply", ".pcd"):
        raise ConfigError(f"{path}: expected a .ply or .pcd file name")
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    with atomic_path(path) as tmp:
        if len(p) == 0:       # open3d refuses empty clouds; an empty map is still a valid file
            tmp.write_text(_EMPTY_PCD if path.suffix == ".pcd" else _EMPTY_PLY, encoding="ascii")
        elif not o3d.io.write_point_cloud(tmp, cloud, write_ascii=False):
            raise OSError(f"{path}: open3d could not write the point cloud")
