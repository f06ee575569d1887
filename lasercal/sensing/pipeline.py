"""The one per-frame path from an image to a local map, shared by every command.

:class:`FramePipeline` runs, for one frame, the stripe detector
(:func:`lasercal.sensing.stripe.detect_stripe`, with the laser-off twin subtracted where one is
given, searching only the image rectangle the laser sheet can reach), the triangulation
(:class:`lasercal.sensing.triangulate.Triangulator`) and the local map
(:class:`lasercal.sensing.localmap.LocalMapper`), with the per-rig work done once. ``lasercal
reconstruct`` (:func:`lasercal.sensing.reconstruct.reconstruct`), ``lasercal navigate``
(:func:`lasercal.nav.replay.replay_sequence`) and the simulator's camera sensor all call it, so
the same frame gives the same points and obstacles in each. :class:`PointCollector` gathers the
valid points of many frames for ``points.ply``.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from typing import Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from lasercal.errors import ConfigError, InputImageError, LasercalWarning
from lasercal.rig import Rig
from lasercal.sensing.localmap import FrameMap, LocalMapConfig, LocalMapper
from lasercal.sensing.stripe import StripeConfig, StripeDetection, detect_stripe
from lasercal.sensing.stripe.color import ColorChoice, ColorResolver
from lasercal.sensing.triangulate import Triangulated, Triangulator, require_laser, plane_region

__all__ = ["FramePipeline", "FrameResult", "PointCollector", "inside_convex", "stripe_config"]

_Preset = Literal["default", "fast", "paper", "steger"]
_Orientation = Literal["auto", "horizontal", "vertical"]
_PRESETS: tuple[_Preset, ...] = ("default", "fast", "paper", "steger")
_ORIENTATIONS: tuple[_Orientation, ...] = ("auto", "horizontal", "vertical")
_OUTSIDE_CHECKS = 5  # frames with almost no stripe searched whole, at most (one detection each)


def stripe_config(preset: str = "default", orientation: str | None = None) -> StripeConfig:
    """The stripe detector's configuration: a named preset, its orientation optionally replaced.

    Parameters
    ----------
    preset : {"default", "fast", "paper", "steger"}
        :meth:`lasercal.sensing.stripe.StripeConfig.preset`.
    orientation : {"auto", "horizontal", "vertical"} or None
        The scan direction (one centre per image column for ``horizontal``, per row for
        ``vertical``, chosen per frame for ``auto``). None: the preset's own (``horizontal`` for
        ``fast``, ``auto`` for the others).

    Returns
    -------
    StripeConfig

    Raises
    ------
    ConfigError
        For another preset or orientation.

    Examples
    --------
    >>> stripe_config("fast").orientation, stripe_config("fast", "vertical").orientation
    ('horizontal', 'vertical')
    """
    name = next((p for p in _PRESETS if p == preset), None)
    if name is None:
        raise ConfigError(f"preset: expected one of {', '.join(_PRESETS)}, got {preset!r}")
    config = StripeConfig.preset(name)
    if orientation is None:
        return config
    scan = next((o for o in _ORIENTATIONS if o == orientation), None)
    if scan is None:
        raise ConfigError(f"orientation: expected one of {', '.join(_ORIENTATIONS)}, "
                          f"got {orientation!r}")
    return replace(config, orientation=scan)


class FrameResult(NamedTuple):
    """What :class:`FramePipeline` found in one frame (a tuple: ``det, tri, fm = pipe(image)``).

    Attributes
    ----------
    detection : StripeDetection
        The stripe centres, pixels.
    tri : Triangulated
        Their 3-D points, frame C, with ``valid`` and ``sigma_z``.
    frame_map : FrameMap
        The local map: obstacles and the per-column scan, robot frame.
    """

    detection: StripeDetection
    tri: Triangulated
    frame_map: FrameMap


class FramePipeline:
    """Stripe detection, triangulation and local map of one frame, per-rig work done once.

    Parameters
    ----------
    rig : Rig
        With a laser plane.
    preset : {"default", "fast", "paper", "steger"}
        Stripe detector preset.
    orientation : {"auto", "horizontal", "vertical"} or None
        Stripe orientation; None: the preset's (:func:`stripe_config`).
    color : {"auto", "red", "green", "blue", "white"}
        The laser's colour. ``auto``: the rig's ``laser_color`` when it records one, else
        chosen on the first frame that shows a stripe
        (:class:`lasercal.sensing.stripe.color.ColorResolver`); :attr:`color` says which.
    localmap : LocalMapConfig, optional
    crop_to_plane : bool
        Search only the rectangle where the sheet can appear
        (:func:`lasercal.sensing.triangulate.plane_region`, computed once here); a peak outside it
        cannot be the stripe and would triangulate to no point.

    Attributes
    ----------
    n_outside_valid : int
        Valid points so far whose pixel lies outside the rig's valid-intrinsics region
        (``Rig.valid_region_px``; 0 when the rig records none).

    Raises
    ------
    LasercalError
        If the rig has no laser plane.
    ConfigError
        For an unknown preset, orientation or colour.
    """

    def __init__(self, rig: Rig, *, preset: str = "default", orientation: str | None = None,
                 color: str = "auto", localmap: LocalMapConfig | None = None,
                 crop_to_plane: bool = True) -> None:
        require_laser(rig)
        self.rig = rig
        self.triangulator = Triangulator(rig)
        self.region = plane_region(rig) if crop_to_plane else None
        self._color = ColorResolver(color, stripe_config(preset, orientation),
                                    recorded=rig.laser_color, region=self.region)
        self._localmap = LocalMapConfig() if localmap is None else localmap
        self._mappers: dict[str, LocalMapper] = {}
        self._gray: tuple[int, str] = (0, "")  # grayscale frames seen by a colour detector, first
        self.n_outside_valid = 0  # valid points beyond the rig's valid-intrinsics region
        self._n_valid = 0
        self._outside: tuple[int, int, str] = (0, 0, "")  # sparse frames checked, stripe outside

    @property
    def stripe_config(self) -> StripeConfig:
        """The stripe detector's configuration (its colour the run's, once decided)."""
        return self._color.config

    @property
    def color(self) -> ColorChoice | None:
        """The laser colour used and why; None while ``auto`` has seen no frame."""
        return self._color.choice

    def mapper(self, orientation: str) -> LocalMapper:
        """The local mapper for a stripe orientation (built on first use)."""
        if orientation not in self._mappers:
            self._mappers[orientation] = LocalMapper(self.rig, config=self._localmap,
                                                     orientation=orientation)
        return self._mappers[orientation]

    def __call__(self, image: NDArray[np.uint8], *, off: NDArray[np.uint8] | None = None,
                 frame: int = -1, name: str = "image") -> FrameResult:
        """Detect, triangulate and map one frame.

        Parameters
        ----------
        image : (H, W, 3) uint8 RGB or (H, W) gray
            The size of the rig's camera.
        off : same, optional
            Laser-off twin.
        frame : int
            Frame index (kept in the points and the map).
        name : str
            The frame's name, for the error message.

        Returns
        -------
        FrameResult

        Raises
        ------
        InputImageError
            If the image's size is not the rig's camera's, or the twin's not the image's.
        """
        h, w = image.shape[:2]
        cam = self.rig.camera
        if (w, h) != (cam.width, cam.height):
            raise InputImageError(f"{name}: image is {w}x{h} but the rig's camera is "
                                  f"{cam.width}x{cam.height}; use the rig calibrated for this "
                                  "camera")
        config = self._color.config_for(image, off, name)
        if config.color != "gray" and _is_grayscale(image):
            self._gray = (self._gray[0] + 1, self._gray[1] or name)
        det = detect_stripe(image, off=off, config=config, region=self.region)
        self._check_outside(image, off, config, det, name)
        tri = self.triangulator(det.uv, sigma_px=det.sigma_px, frame=frame,
                                orientation=det.orientation)
        if self.rig.valid_region_px is not None:
            uv = det.uv[tri.valid]
            self._n_valid += len(uv)
            self.n_outside_valid += int(np.count_nonzero(
                ~inside_convex(uv, self.rig.valid_region_px)))
        return FrameResult(det, tri, self.mapper(det.orientation)(tri, frame=frame))

    def _check_outside(self, image: NDArray[np.uint8], off: NDArray[np.uint8] | None,
                       config: StripeConfig, det: StripeDetection, name: str) -> None:
        """On the first few frames with almost no stripe in the region, search the whole frame.

        A stripe found there but not in the region lies where the rig's laser sheet cannot
        be: an image upside down, or a rig of another camera. :meth:`finish` says so.
        """
        checked, outside, first = self._outside
        if self.region is None or checked >= _OUTSIDE_CHECKS:
            return
        r0, r1, c0, c1 = self.region
        span = c1 - c0 if det.orientation == "horizontal" else r1 - r0
        if len(det.uv) >= 0.1 * span:
            return
        whole = detect_stripe(image, off=off, config=config)
        if len(whole.uv) >= max(3 * len(det.uv), 0.3 * span):
            outside, first = outside + 1, first or name
        self._outside = (checked + 1, outside, first)

    def finish(self) -> None:
        """Warn once about the run's grayscale frames and points; call after the last frame.

        A grayscale frame (one channel, or R = G = B) holds no colour, so a colour detector
        cannot tell the laser from white. One :class:`LasercalWarning` names the first such
        frame and the count, rather than one per frame. Others count the points outside the
        rig's valid-intrinsics region (:attr:`n_outside_valid`), and the frames whose stripe
        lies outside the region the laser sheet can reach.
        """
        checked, outside, first = self._outside
        if outside:
            warnings.warn(f"laser sheet: in {outside} of the {checked} frame(s) with almost no "
                          f"stripe where the rig's laser plane can put it (first {first}), a "
                          "stripe lies elsewhere in the image: is it upside down, or the rig "
                          "another camera's? (--no-crop searches the whole image)",
                          LasercalWarning, stacklevel=2)
            self._outside = (0, 0, "")
        if self.n_outside_valid:
            warnings.warn(f"valid-intrinsics region: {self.n_outside_valid} of {self._n_valid} "
                          "points lie where the calibration saw no board corner; their depth "
                          "rests on an extrapolated lens model", LasercalWarning, stacklevel=2)
        count, first = self._gray
        if not count:
            return
        warnings.warn(f"grayscale frames: the {self.stripe_config.color} laser cannot be told "
                      f"from white; {count} frame(s) are grayscale (first {first}) and their "
                      "stripe is likely missed; use colour frames", LasercalWarning, stacklevel=2)
        self._gray = (0, "")


def inside_convex(uv: NDArray[np.float64], polygon: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which pixels lie in a convex polygon (either winding; the border counts as inside).

    Parameters
    ----------
    uv : (N, 2) float array
    polygon : (K, 2) float array
        Convex, vertices in order (``Rig.valid_region_px``).

    Returns
    -------
    (N,) bool array

    Examples
    --------
    >>> square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    >>> inside_convex(np.array([[5.0, 5.0], [11.0, 5.0]]), square).tolist()
    [True, False]
    """
    a = polygon
    e = np.roll(a, -1, axis=0) - a
    cross = e[None, :, 0] * (uv[:, None, 1] - a[None, :, 1]) - e[None, :, 1] * (
        uv[:, None, 0] - a[None, :, 0])
    return np.all(cross >= 0, axis=1) | np.all(cross <= 0, axis=1)


def _is_grayscale(image: NDArray[np.uint8]) -> bool:
    """One channel, or three equal ones (a subsample is compared first: colour fails fast)."""
    if image.ndim == 2 or image.shape[2] == 1:
        return True
    for view in (image[::16, ::16], image):
        if not (np.array_equal(view[..., 0], view[..., 1])
                and np.array_equal(view[..., 1], view[..., 2])):
            return False
    return True


class PointCollector:
    """The valid points of many frames, kept per frame and concatenated once at the end.

    Examples
    --------
    >>> from lasercal.sensing.triangulate import Triangulated
    >>> tri = Triangulated(p_cam=np.ones((2, 3)), valid=np.array([True, False]),
    ...                    sigma_z=np.zeros(2), uv=np.zeros((2, 2)), frame=4)
    >>> points = PointCollector()
    >>> points.add(tri)
    >>> points.arrays()[2]
    array([4], dtype=int32)
    """

    def __init__(self) -> None:
        self._parts: list[tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int32],
                                NDArray[np.float64]]] = []

    def add(self, tri: Triangulated) -> None:
        """Keep a frame's valid points (``tri.frame`` is their frame index)."""
        ok = tri.valid
        self._parts.append((tri.p_cam[ok], tri.uv[ok],
                            np.full(int(ok.sum()), tri.frame, np.int32), tri.sigma_z[ok]))

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int32],
                              NDArray[np.float64]]:
        """All points so far, as ``points.ply`` holds them.

        Returns
        -------
        p_cam : (N, 3) float array, metres, frame C
        uv : (N, 2) float array, pixels
        frame : (N,) int32 array
        sigma_z : (N,) float array, metres
        """
        if not self._parts:
            return np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0, np.int32), np.zeros(0)
        p, uv, fr, s = (np.concatenate(a) for a in zip(*self._parts, strict=True))
        return p, uv, fr, s
