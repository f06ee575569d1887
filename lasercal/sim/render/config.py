"""The renderer's tunables and the laser projector's description, with the committed defaults.

Every accuracy target in lasercal is measured on images rendered with :data:`DEFAULT_RENDER` and
:func:`paper_laser` (``docs/renderer.md`` says how the values were chosen: they were compared with
real images of other people's rigs). Change a default only together with the targets that refer
to it.

Radiometric units: "full scale" is the linear sensor signal that saturates the 8-bit output
(255). A white (albedo 1) surface facing the light returns ``ambient + light`` full scale.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from lasercal.camera import Camera
from lasercal.errors import ConfigError
from lasercal.frames import Mount
from lasercal.laser_plane import LaserPlane

__all__ = ["DEFAULT_RENDER", "LaserSpec", "RenderConfig", "paper_camera", "paper_laser",
           "paper_mount"]


@dataclass(frozen=True)
class RenderConfig:
    """How an image is formed: sampling, light, optics, sensor.

    Parameters
    ----------
    mode : {"quality", "fast"}
        ``quality``: float64, adaptive ``supersample`` x ``supersample`` sampling of every pixel
        that holds an edge, a texture change or the laser sheet (the others are uniform at the
        pixel scale and take one sample). ``fast``: float32, one ray per pixel centre (rays
        cached by :class:`lasercal.sim.render.Renderer`), laser shading only near the sheet.
    supersample : int
        Sub-samples per pixel and axis in quality mode. OpenCV's corner detector on a 3x3
        render lands about 0.09 px RMS from the truth (aliasing); 6x6 about 0.05 px.
    ambient : float
        Non-directional light: radiance of a white surface, full scale.
    light : float
        Directional light on a surface facing it (Lambert ``max(0, n . l)``), full scale.
    light_dir_cam : (3,) floats
        Direction toward the light in frame C for board views (above and behind the camera).
    light_dir_world : (3,) floats
        Direction toward the light in frame W for world views (from above).
    background : float
        Radiance of rays that hit nothing (board views: the room behind the board), full scale.
    blur_sigma_px : float
        Standard deviation of the Gaussian point spread function, pixels (0 disables).
    gamma : float
        Sensor encoding: ``out = 255 * signal ** (1 / gamma)``.
    full_well_e : float
        Electrons at full scale; shot noise std is ``sqrt(signal / full_well_e)`` full scale.
    read_noise : float
        Signal-independent noise std, full scale.
    speckle_contrast : float
        Laser speckle contrast ``std / mean`` of the multiplicative speckle factor, 0..1
        (0 disables speckle; 1 is fully developed speckle).
    speckle_grain_px : float
        Standard deviation, pixels, of the Gaussian low-pass applied to the complex speckle field;
        the speckle intensity decorrelates (1/e) over ``sqrt(2) * speckle_grain_px``.
    shadows : bool
        Test the segment from the emitter to each lit point against the scene (laser shadows).
    lit_threshold : float
        A pixel is in the ``lit`` truth mask when its laser radiance (super-sampled mean, red
        channel, before speckle, blur and noise) is at least this, full scale.
    edge_supersample : int
        Quality mode: pixels whose ``supersample``^2 sub-samples saw more than one face or
        albedo (edges) are sampled again with ``edge_supersample``^2 sub-samples; 1 disables.
        With 6 then 12, OpenCV's corner detector lands as close to the truth as with 24.
    band_sigmas : float
        Laser shading is evaluated only where the distance to the sheet is under this many
        1/e^2 half-widths (the Gaussian there is below ``exp(-2 band^2)``).
    ripple_px, ripple_period : float
        The distortion lasercal's camera model does not have (so calibration from rendered
        images cannot be exact, and tests cannot flatter the solver): a radial ripple of
        amplitude ``ripple_px`` pixels and period ``ripple_period`` in normalised radius
        (``rho = |((u - cx)/fx, (v - cy)/fy)|``), applied after the lens distortion, like a
        lens's mid-spatial-frequency polishing error. No low-order polynomial absorbs it: it
        leaves its RMS (~0.7 ``ripple_px``) in the reprojection error and biases no parameter.
        Off (0) in :data:`DEFAULT_RENDER`, whose targets speak of "the true rig", which must then
        be exactly the camera model; :meth:`RenderConfig.unmodelled` turns it on (0.05 px) for
        the sets that check how the solvers behave outside their model, and ``calib_data/``
        carries it.
    sensor_tilt_deg : (2,) floats
        Tilt of the sensor about x and y (OpenCV's ``tauX, tauY``), a homography after the
        ripple. Off by default: a 5-term fit absorbs it almost exactly into ``cx, cy, p1, p2``
        (0.1 deg moves the fitted principal point by ~1 px), so it biases parameters instead of
        showing in residuals.
    """

    mode: Literal["quality", "fast"] = "quality"
    supersample: int = 6
    edge_supersample: int = 12
    ambient: float = 0.25
    light: float = 0.35
    light_dir_cam: tuple[float, float, float] = (0.3, -1.0, -0.8)
    light_dir_world: tuple[float, float, float] = (0.3, 0.2, 1.0)
    background: float = 0.25
    blur_sigma_px: float = 0.8
    gamma: float = 2.2
    full_well_e: float = 6000.0
    read_noise: float = 0.002
    speckle_contrast: float = 0.5
    speckle_grain_px: float = 0.8
    shadows: bool = True
    lit_threshold: float = 0.05
    band_sigmas: float = 2.5
    ripple_px: float = 0.0
    ripple_period: float = 0.12
    sensor_tilt_deg: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.mode not in ("quality", "fast"):
            raise ConfigError(f"RenderConfig.mode: expected 'quality' or 'fast', got {self.mode!r}")
        if int(self.supersample) < 1 or int(self.edge_supersample) < 1:
            raise ConfigError("RenderConfig.supersample, edge_supersample: expected >= 1, got "
                             f"{self.supersample}, {self.edge_supersample}")
        if not 0.0 <= self.speckle_contrast <= 1.0:
            raise ConfigError(
                f"RenderConfig.speckle_contrast: expected 0..1, got {self.speckle_contrast}")
        for name in ("ambient", "light", "background", "blur_sigma_px", "read_noise",
                     "speckle_grain_px", "lit_threshold"):
            if not np.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                raise ConfigError(f"RenderConfig.{name}: expected a finite value >= 0")
        if self.ripple_period <= 0 or not np.isfinite(self.ripple_px):
            raise ConfigError("RenderConfig.ripple_period must be positive, ripple_px finite")
        if self.gamma <= 0 or self.full_well_e <= 0 or self.band_sigmas <= 0:
            raise ConfigError("RenderConfig: gamma, full_well_e and band_sigmas must be positive")

    def fast(self) -> RenderConfig:
        """The same look in fast mode (no super-sampling, float32, cached rays).

        Returns
        -------
        RenderConfig
        """
        return replace(self, mode="fast", supersample=1, edge_supersample=1)

    def unmodelled(self, ripple_px: float = 0.05) -> RenderConfig:
        """The same look with the radial ripple the camera model lacks (see ``ripple_px``).

        Parameters
        ----------
        ripple_px : float
            Amplitude, pixels.

        Returns
        -------
        RenderConfig
        """
        return replace(self, ripple_px=ripple_px)

    def noiseless(self) -> RenderConfig:
        """The same scene without sensor noise and speckle (blur and gamma kept).

        Returns
        -------
        RenderConfig
        """
        return replace(self, full_well_e=1e12, read_noise=0.0, speckle_contrast=0.0)


#: The documented defaults every accuracy target in lasercal is measured under.
DEFAULT_RENDER = RenderConfig()


def _unit(v: ArrayLike, name: str) -> NDArray[np.float64]:
    a = np.asarray(v, dtype=np.float64).ravel()
    norm = float(np.linalg.norm(a)) if a.shape == (3,) else 0.0
    if a.shape != (3,) or not np.isfinite(norm) or norm < 1e-12:
        raise ConfigError(f"LaserSpec.{name}: expected a finite non-zero 3-vector, got {str(v)}")
    return a / norm


@dataclass(frozen=True, eq=False)
class LaserSpec:
    """A line-laser projector: its sheet, emitter, fan and power.

    Parameters
    ----------
    plane : LaserPlane
        The sheet, frame C.
    origin_cam : (3,) float array or None
        Emitter position in frame C, metres. None: where the plane crosses the camera's y axis,
        ``[0, d, 0]`` (the paper's model, eq 5-7); moved onto the plane if given slightly off it.
    fan_deg : float
        Full fan angle of the sheet, degrees; points outside the fan are not lit.
    direction_cam : (3,) float array or None
        Central direction of the fan, frame C; projected into the sheet. None: camera z
        projected into the sheet.
    thickness_m : float
        1/e^2 half-width of the Gaussian profile across the sheet at the emitter, metres.
    divergence_rad : float
        Growth of that half-width per metre of range: ``w(r) = thickness_m + divergence_rad r``.
    power : float
        Laser radiance of a white surface 1 m from the emitter, at normal incidence on the sheet's
        centre line, full scale (before speckle). Irradiance falls as ``1 / r`` along the fan
        (a line laser spreads in one dimension) and as ``w(1 m) / w(r)`` across it.
    color_rgb : (3,) floats
        Relative response of the camera's R, G, B channels to the laser.
    on : bool
        False renders the laser-off twin of the same view.
    """

    plane: LaserPlane
    origin_cam: NDArray[np.float64] | None = None
    fan_deg: float = 70.0
    direction_cam: NDArray[np.float64] | None = None
    thickness_m: float = 1.0e-3
    divergence_rad: float = 2.0e-3
    power: float = 3.0
    color_rgb: tuple[float, float, float] = (1.0, 0.2, 0.15)
    on: bool = True
    _e2: NDArray[np.float64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        n, k = self.plane.n, self.plane.k
        if self.origin_cam is None:
            if abs(n[1]) < 1e-9:
                raise ConfigError("LaserSpec.origin_cam: the sheet contains the camera y axis; "
                                 "give the emitter position explicitly")
            origin = np.array([0.0, k / n[1], 0.0])
        else:
            origin = np.asarray(self.origin_cam, dtype=np.float64).ravel()
            if origin.shape != (3,) or not np.all(np.isfinite(origin)):
                raise ConfigError(f"LaserSpec.origin_cam: expected a finite 3-vector, got {origin}")
            origin = origin - (origin @ n - k) * n
        d = _unit([0.0, 0.0, 1.0] if self.direction_cam is None else self.direction_cam,
                  "direction_cam")
        d = d - (d @ n) * n
        if np.linalg.norm(d) < 1e-6:
            raise ConfigError("LaserSpec.direction_cam: lies along the sheet's normal")
        d = d / np.linalg.norm(d)
        if not 0 < self.fan_deg < 360:
            raise ConfigError(f"LaserSpec.fan_deg: expected 0..360, got {self.fan_deg}")
        if self.thickness_m <= 0 or self.divergence_rad < 0 or self.power < 0:
            raise ConfigError("LaserSpec: thickness_m must be > 0, divergence_rad and power >= 0")
        for a in (origin, d):
            a.setflags(write=False)
        object.__setattr__(self, "origin_cam", origin)
        object.__setattr__(self, "direction_cam", d)
        object.__setattr__(self, "_e2", np.cross(n, d))

    @overload
    def half_width(self, r: float) -> float: ...
    @overload
    def half_width(self, r: NDArray[np.floating]) -> NDArray[np.floating]: ...
    def half_width(self, r: float | NDArray[np.floating]) -> float | NDArray[np.floating]:
        """1/e^2 half-width of the sheet at range ``r`` from the emitter, metres.

        Parameters
        ----------
        r : float or float array, metres

        Returns
        -------
        float or float array, metres
        """
        return self.thickness_m + self.divergence_rad * r

    def off(self) -> LaserSpec:
        """The same projector switched off.

        Returns
        -------
        LaserSpec
        """
        return replace(self, on=False)


def paper_laser(
    *,
    tilt_deg: float = 5.0,
    baseline_m: float = 0.06,
    roll_deg: float = 0.0,
    **kwargs: object,
) -> LaserSpec:
    """The paper's rig: a red line laser ``d`` below the camera, tilted ``alpha`` down (eq 5-14).

    Pair it with ``Camera.ideal(640, 480, f=600.0)`` and ``Mount(height_m=0.25)``.

    Parameters
    ----------
    tilt_deg : float
        ``alpha``, degrees (positive toward the floor).
    baseline_m : float
        ``d``, metres (positive: laser below the camera).
    roll_deg : float
        Roll of the sheet about the optical axis, degrees.
    **kwargs
        Other :class:`LaserSpec` fields.

    Returns
    -------
    LaserSpec

    Examples
    --------
    >>> spec = paper_laser()
    >>> spec.origin_cam.round(6).tolist()
    [0.0, 0.06, 0.0]
    """
    plane = LaserPlane.from_tilt_baseline(np.deg2rad(tilt_deg), baseline_m, np.deg2rad(roll_deg))
    # kwargs are LaserSpec fields of several types; LaserSpec checks each value
    return LaserSpec(plane=plane, **kwargs)  # type: ignore[arg-type]


def paper_camera() -> Camera:
    """The paper's camera: VGA, f = 600 px, principal point at the centre, no distortion.

    Returns
    -------
    Camera
    """
    return Camera.ideal(640, 480, f=600.0, name="paper")


def paper_mount() -> Mount:
    """The paper's mount: camera 0.25 m above the floor, level, over the robot origin.

    Returns
    -------
    Mount
    """
    return Mount(height_m=0.25)
