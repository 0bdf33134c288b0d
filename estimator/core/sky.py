"""Sky models: Preetham (Appendix A of the reference, after Preetham et al. 1999) and Lalonde-Matthews
(Sec. 4.2.2), evaluated over arrays of world-frame directions, and their equirectangular rendering.

Directions are world-frame unit vectors (+Z up, +Y north, +X east). Output is linear RGB (Rec. 709 / sRGB
primaries, D65), via CIE xyY -> XYZ -> linear sRGB.

Equirectangular images follow Blender's Environment Texture with default mapping, so that a sky image made
here, loaded into a World, puts the sun where the project's sun lamp points. For a direction d, the column
is ``u = 0.5 - atan2(d_y, d_x) / 2pi`` (of the width) and the row from the top is ``0.5 - asin(d_z) / pi``
(of the height): east is the centre column, north a quarter of the way across.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .errors import InputError
from .geometry import as_unit, sun_vector

TURBIDITY_RANGE = (1.7, 10.0)
# Blender's PREETHAM radiance / preetham_radiance (kcd/m^2); measured 0.0600 +- 0.0001 (benchmarks/bench_sky.py).
BLENDER_PREETHAM_SCALE = 0.06

# Appendix A, Eq. A.5: Perez coefficients (A..E) as [T, 1] rows, for Y, x and y.
PEREZ_Y = np.array([[0.1787, -1.4630], [-0.3554, 0.4275], [-0.0227, 5.3251], [0.1206, -2.5771], [-0.0670, 0.3703]])
PEREZ_x = np.array([[-0.0193, -0.2592], [-0.0665, 0.0008], [-0.0004, 0.2125], [-0.0641, -0.8989], [-0.0033, 0.0452]])
PEREZ_y = np.array([[-0.0167, -0.2608], [-0.0950, 0.0092], [-0.0079, 0.2102], [-0.0441, -1.6537], [-0.0109, 0.0529]])

# Eq. A.4: zenith chromaticity, [T^2, T, 1] x M x [theta_s^3, theta_s^2, theta_s, 1].
ZENITH_x = np.array([[0.0017, -0.0037, 0.0021, 0.000], [-0.0290, 0.0638, -0.0320, 0.0039],
                     [0.1169, -0.2120, 0.0605, 0.2589]])
ZENITH_y = np.array([[0.0028, -0.0061, 0.0032, 0.000], [-0.0421, 0.0897, -0.0415, 0.0052],
                     [0.1535, -0.2676, 0.0667, 0.2669]])

# CIE XYZ -> linear sRGB (IEC 61966-2-1, D65).
XYZ_TO_SRGB = np.array([[3.2404542, -1.5371385, -0.4985314],
                        [-0.9692660, 1.8760108, 0.0415560],
                        [0.0556434, -0.2040259, 1.0572252]])

_HORIZON_THETA = math.pi / 2 - 1e-3  # the Perez term 1/cos(theta) diverges at the horizon


def check_turbidity(turbidity: float) -> float:
    t = float(turbidity)
    lo, hi = TURBIDITY_RANGE
    if not math.isfinite(t) or not lo <= t <= hi:
        raise InputError(f"--turbidity: {turbidity} is outside the Preetham model's range [{lo}, {hi}]")
    return t


def perez(coeffs: np.ndarray, theta, gamma) -> np.ndarray:
    """Eq. A.2: ``(1 + A e^{B/cos theta})(1 + C e^{D gamma} + E cos^2 gamma)``; angles in radians."""
    A, B, C, D, E = coeffs
    theta = np.minimum(theta, _HORIZON_THETA)
    return (1 + A * np.exp(B / np.cos(theta))) * (1 + C * np.exp(D * gamma) + E * np.cos(gamma) ** 2)


def perez_coefficients(turbidity: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Y, x, y) Perez coefficient vectors A..E for a turbidity (Eq. A.5)."""
    tv = np.array([turbidity, 1.0])
    return PEREZ_Y @ tv, PEREZ_x @ tv, PEREZ_y @ tv


def zenith_xyY(turbidity: float, theta_sun: float) -> tuple[float, float, float]:
    """Zenith chromaticity (Eq. A.4) and absolute luminance in kcd/m^2 (Eq. A.3); theta_sun in radians."""
    T = turbidity
    tv = np.array([T * T, T, 1.0])
    sv = np.array([theta_sun**3, theta_sun**2, theta_sun, 1.0])
    xz = float(tv @ ZENITH_x @ sv)
    yz = float(tv @ ZENITH_y @ sv)
    chi = (4.0 / 9.0 - T / 120.0) * (math.pi - 2 * theta_sun)
    Yz = (4.0453 * T - 4.9710) * math.tan(chi) - 0.2155 * T + 2.4192
    return xz, yz, Yz


def xyY_to_linear_srgb(x, y, Y) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    y = np.maximum(np.asarray(y, dtype=np.float64), 1e-9)
    Y = np.asarray(Y, dtype=np.float64)
    X = x / y * Y
    Z = (1 - x - y) / y * Y
    return np.stack([X, Y, Z], axis=-1) @ XYZ_TO_SRGB.T


def _angles(directions, sun_dir) -> tuple[np.ndarray, np.ndarray, float]:
    d = as_unit(directions, "directions")
    s = as_unit(sun_dir, "sun direction")
    theta = np.arccos(np.clip(d[..., 2], -1, 1))
    gamma = np.arccos(np.clip(d @ s, -1, 1))
    theta_sun = float(np.arccos(np.clip(s[2], -1, 1)))
    return theta, gamma, theta_sun


def preetham_radiance(directions, sun_dir, turbidity: float) -> np.ndarray:
    """Preetham sky (Eq. A.1 to A.5) as linear sRGB for world directions (..., 3). Luminance unit: kcd/m^2.

    Directions below the horizon take the horizon value, as Blender's PREETHAM sky does.
    """
    T = check_turbidity(turbidity)
    theta, gamma, theta_sun = _angles(directions, sun_dir)
    cY, cx, cy = perez_coefficients(T)
    xz, yz, Yz = zenith_xyY(T, theta_sun)
    x = xz * perez(cx, theta, gamma) / perez(cx, 0.0, theta_sun)
    y = yz * perez(cy, theta, gamma) / perez(cy, 0.0, theta_sun)
    Y = Yz * perez(cY, theta, gamma) / perez(cY, 0.0, theta_sun)
    return xyY_to_linear_srgb(x, y, Y)


def preetham_relative_luminance(directions, sun_dir, turbidity: float) -> np.ndarray:
    """``F_Y(theta, gamma) / F_Y(0, theta_sun)``: the Preetham luminance distribution, 1 at the zenith.

    This is the Lalonde-Matthews f_P: the zenith normalisation of Eq. A.1 without the absolute zenith
    luminance, whose role the fitted colour weight w_sky takes over (note under Eq. A.4).
    """
    T = check_turbidity(turbidity)
    theta, gamma, theta_sun = _angles(directions, sun_dir)
    cY, _, _ = perez_coefficients(T)
    return perez(cY, theta, gamma) / perez(cY, 0.0, theta_sun)


@dataclass(frozen=True)
class LMParams:
    """The 11 Lalonde-Matthews parameters (Sec. 4.2.2): w_sun (RGB), w_sky (RGB), beta, kappa, turbidity,
    and the sun position as elevation and azimuth in degrees (world frame)."""

    sun_elevation_deg: float = 45.0
    sun_azimuth_deg: float = 180.0
    turbidity: float = 3.0
    w_sun: tuple[float, float, float] = (20000.0, 19000.0, 17000.0)
    w_sky: tuple[float, float, float] = (0.35, 0.45, 0.65)
    beta: float = 100.0
    kappa: float = 0.025

    def __post_init__(self):
        check_turbidity(self.turbidity)
        for name in ("w_sun", "w_sky"):
            w = np.asarray(getattr(self, name), dtype=np.float64)
            if w.shape != (3,) or not np.all(np.isfinite(w)) or np.any(w < 0):
                raise InputError(f"--{name.replace('_', '-')}: expected three finite values >= 0")
        if not (math.isfinite(self.beta) and self.beta > 0):
            raise InputError(f"--beta: must be > 0, got {self.beta}")
        if not (math.isfinite(self.kappa) and self.kappa > 0):
            raise InputError(f"--kappa: must be > 0, got {self.kappa}")
        sun_vector(self.sun_elevation_deg, self.sun_azimuth_deg)  # validates the angles

    @property
    def sun_dir(self) -> np.ndarray:
        return sun_vector(self.sun_elevation_deg, self.sun_azimuth_deg)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["w_sun"] = list(self.w_sun)
        d["w_sky"] = list(self.w_sky)
        return d

    def vector(self) -> np.ndarray:
        """The 11 numbers in a fixed order: w_sun(3), w_sky(3), beta, kappa, turbidity, elevation, azimuth."""
        return np.array([*self.w_sun, *self.w_sky, self.beta, self.kappa, self.turbidity,
                         self.sun_elevation_deg, self.sun_azimuth_deg], dtype=np.float64)


def lm_sun(gamma, beta: float, kappa: float) -> np.ndarray:
    """Lalonde-Matthews sun lobe ``exp(-beta exp(-kappa / gamma))``, gamma in radians from the sun.

    The reference prints ``cos gamma`` in the inner denominator; that form brightens *away* from the sun
    (it tends to 1 at gamma = 90 deg), so we follow the original model of Lalonde & Matthews (3DV 2014),
    where gamma is the angle itself: 1 at the sun, ``exp(-beta)`` far from it.
    """
    g = np.maximum(np.asarray(gamma, dtype=np.float64), 1e-9)
    return np.exp(-beta * np.exp(-kappa / g))


def lm_sun_solid_angle(beta: float, kappa: float) -> float:
    """``integral of f_sun over the sphere`` in steradians: the sun's irradiance is ``w_sun`` times this."""
    g = np.concatenate([np.geomspace(1e-7, 0.2, 4000), np.linspace(0.2, np.pi, 2000)[1:]])
    f = lm_sun(g, beta, kappa) * np.sin(g)
    return float(2 * np.pi * np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(g)))


def sky_irradiance(radiance_fn, n_theta: int = 48, n_phi: int = 96) -> np.ndarray:
    """Irradiance on a horizontal surface, ``integral of L(d) cos(theta) d omega`` over the upper hemisphere,
    for ``radiance_fn(directions (..., 3)) -> (..., C)`` (midpoint rule)."""
    th = (np.arange(n_theta) + 0.5) / n_theta * (np.pi / 2)
    ph = (np.arange(n_phi) + 0.5) / n_phi * 2 * np.pi
    T, P = np.meshgrid(th, ph, indexing="ij")
    d = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], axis=-1)
    w = (np.cos(T) * np.sin(T) * (np.pi / 2 / n_theta) * (2 * np.pi / n_phi))[..., None]
    return np.sum(radiance_fn(d) * w, axis=(0, 1))


def lm_radiance(directions, params: LMParams) -> np.ndarray:
    """``f_LM = w_sun f_sun(beta, kappa, l_sun) + w_sky f_P(t, l_sun)`` as linear RGB for directions (..., 3)."""
    theta, gamma, _ = _angles(directions, params.sun_dir)
    f_sky = preetham_relative_luminance(directions, params.sun_dir, params.turbidity)
    f_sun = lm_sun(gamma, params.beta, params.kappa)
    return f_sun[..., None] * np.asarray(params.w_sun) + f_sky[..., None] * np.asarray(params.w_sky)


def equirect_directions(width: int) -> np.ndarray:
    """World directions of the pixel centres of a W x W/2 equirectangular image (row 0 at the top)."""
    if int(width) != width or width < 4 or width % 2:
        raise InputError(f"--width: must be an even integer >= 4, got {width}")
    width = int(width)
    height = width // 2
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    phi = (0.5 - u) * 2 * np.pi  # atan2(d_y, d_x)
    el = (0.5 - v) * np.pi
    phi, el = np.meshgrid(phi, el)
    return np.stack([np.cos(el) * np.cos(phi), np.cos(el) * np.sin(phi), np.sin(el)], axis=-1)


def direction_to_equirect_pixel(d, width: int) -> tuple[float, float]:
    """(column, row-from-top) in pixels of world direction d in a W x W/2 equirectangular image."""
    u = as_unit(d, "direction")
    col = (0.5 - math.atan2(u[1], u[0]) / (2 * math.pi)) % 1.0 * width
    row = (0.5 - math.asin(float(np.clip(u[2], -1, 1))) / math.pi) * (width // 2)
    return col, row


def render_preetham(width: int, sun_dir, turbidity: float) -> np.ndarray:
    """Equirectangular Preetham sky, float32 (H, W, 3), linear sRGB."""
    return preetham_radiance(equirect_directions(width), sun_dir, turbidity).astype(np.float32)


def render_lm(width: int, params: LMParams) -> np.ndarray:
    """Equirectangular Lalonde-Matthews sky, float32 (H, W, 3), linear RGB."""
    return lm_radiance(equirect_directions(width), params).astype(np.float32)


def hemisphere_directions(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Directions of a ``size`` x ``size`` view of the upper hemisphere seen from below, as Fig. 4.3: the
    zenith at the centre, the horizon on the circle (zenith angle linear in radius), north up and east to the
    right. Returns (directions (S, S, 3), inside-circle mask (S, S))."""
    c = (np.arange(size) + 0.5) / size * 2 - 1
    x, y = np.meshgrid(c, -c)
    r = np.hypot(x, y)
    theta = np.minimum(r, 1.0) * np.pi / 2
    phi = np.arctan2(y, x)
    d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=-1)
    return d, r <= 1.0


def render_lm_hemisphere(size: int, params: LMParams) -> np.ndarray:
    """The Lalonde-Matthews sky on :func:`hemisphere_directions`, float32 (S, S, 3), zero outside the circle."""
    d, inside = hemisphere_directions(size)
    return (lm_radiance(d, params) * inside[..., None]).astype(np.float32)


def luminance(rgb) -> np.ndarray:
    """Rec. 709 relative luminance of linear RGB (..., 3)."""
    return np.asarray(rgb) @ np.array([0.2126, 0.7152, 0.0722])
