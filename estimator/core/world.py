"""Matching a Blender World and Sun lamp to an estimate, as pure maths (the add-on's bpy side is
``blender_addon/extension/apply.py``):

- the sun of an HDR environment image (its brightest compact region), and the Mapping-node rotation that
  turns the image so that its sun lands on the estimated azimuth, whatever rotation the node had;
- the Sun lamp's strength, colour and angular size: from the end-to-end model's Lalonde-Matthews sky when
  the estimate has one, otherwise from a clear-sky sun-to-sky ratio (Ineichen and Perez 2002, as in pvlib's
  ``clearsky.ineichen``) at the estimated elevation and turbidity, in the radiance units of Blender's
  Preetham sky, so that the lamp and a "Sunlit Sky" world agree as they do in the training renders.

Directions are world-frame unit vectors (+Z up, +Y north, +X east); azimuth is clockwise from north.
Environment images follow :mod:`estimator.core.sky`'s layout (Blender's Environment Texture, default mapping).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .geometry import elevation_azimuth, rotation_z, sun_vector
from .sky import (
    BLENDER_PREETHAM_SCALE,
    check_turbidity,
    equirect_directions,
    lm_sun_solid_angle,
    luminance,
    preetham_radiance,
    sky_irradiance,
)

REAL_SUN_DIAMETER_DEG = 0.53


# ------------------------------------------------------------------------------------ the HDRI's sun


@dataclass(frozen=True)
class ImageSun:
    """The sun of an environment image, in the image's own (texture) frame."""

    direction: tuple[float, float, float]
    elevation_deg: float
    azimuth_deg: float
    solid_angle_sr: float  # of the bright region
    share: float  # of the image's total light (radiance x solid angle) that the region holds
    compact: bool  # small and holding a real share of the light: a sun, not a bright overcast sky


def _reduce(img: np.ndarray, max_width: int) -> np.ndarray:
    """Mean over whole k x k blocks so that the width is at most ``max_width``, kept W x W/2."""
    k = max(1, int(math.ceil(img.shape[1] / max_width)))
    if k > 1:
        h, w = (img.shape[0] // k) * k, (img.shape[1] // k) * k
        img = img[:h, :w].reshape(h // k, k, w // k, k, img.shape[2]).mean(axis=(1, 3))
    w = img.shape[1] - img.shape[1] % 2
    return img[: w // 2, :w]


def find_image_sun(rgb: np.ndarray, max_width: int = 1024) -> ImageSun:
    """The brightest compact region of an equirectangular HDR image (H, W, >=3), row 0 at the top: the
    connected pixels around the brightest one whose luminance is at least half of it, their light-weighted
    mean direction. The image is first reduced by whole blocks to at most ``max_width`` columns."""
    from scipy import ndimage

    img = np.asarray(rgb, dtype=np.float32)
    if img.ndim != 3 or img.shape[2] < 3 or img.shape[1] != 2 * img.shape[0] or img.shape[1] < 8:
        raise InputError(f"environment image: need a W x W/2 equirectangular RGB image, got shape {img.shape}")
    img = _reduce(np.nan_to_num(np.maximum(img[..., :3], 0.0), nan=0.0, posinf=6.5e4), max_width)
    lum = luminance(img)
    H, W = lum.shape
    d = equirect_directions(W)
    el = np.arcsin(np.clip(d[..., 2], -1, 1))
    pix_sr = (2 * math.pi / W) * (math.pi / H) * np.cos(el)
    peak = np.unravel_index(int(np.argmax(lum)), lum.shape)
    labels, _ = ndimage.label(lum >= 0.5 * lum[peak])
    region = labels == labels[peak]
    # the region may wrap around the image's left and right edges
    if region[:, 0].any() and region[:, -1].any():
        wrapped, _ = ndimage.label(np.concatenate([lum >= 0.5 * lum[peak]] * 2, axis=1))
        both = wrapped == wrapped[peak[0], peak[1] + (W if peak[1] < W // 2 else 0)]
        region = both[:, :W] | both[:, W:]
    light = lum * pix_sr
    v = (d[region] * light[region][:, None]).sum(axis=0)
    v /= max(float(np.linalg.norm(v)), 1e-12)
    e, a = elevation_azimuth(v)
    sr = float(pix_sr[region].sum())
    share = float(light[region].sum() / max(float(light.sum()), 1e-12))
    compact = sr < 0.01 and share > 0.02  # under ~6.5 deg across, at least 2 % of the light
    return ImageSun(tuple(float(x) for x in v), float(e), float(a), sr, share, bool(compact))


def image_sky_irradiance(rgb: np.ndarray, sun: ImageSun | None = None, max_width: int = 512) -> float:
    """Horizontal irradiance (luminance, the image's units) of an equirectangular image's upper hemisphere,
    without its sun (directions within 3 deg, or the sun region's own radius, of ``sun``)."""
    img = np.nan_to_num(np.maximum(np.asarray(rgb, dtype=np.float32)[..., :3], 0.0), nan=0.0, posinf=6.5e4)
    img = _reduce(img, max_width)
    H, W = img.shape[:2]
    d = equirect_directions(W)
    el = np.arcsin(np.clip(d[..., 2], -1, 1))
    w = (2 * math.pi / W) * (math.pi / H) * np.cos(el) * np.clip(np.sin(el), 0, None)  # solid angle x cos(zenith)
    lum = luminance(img)
    if sun is not None:
        r = max(3.0, math.degrees(math.sqrt(sun.solid_angle_sr / math.pi)) * 1.5)
        lum = np.where(d @ np.asarray(sun.direction) > math.cos(math.radians(r)), 0.0, lum)
    return float((lum * w).sum())


# ------------------------------------------------------------------------------- Mapping-node rotation


def euler_xyz_matrix(euler_rad) -> np.ndarray:
    """Rotation matrix of Blender's XYZ Euler angles (radians): R = Rz Ry Rx, as the Mapping node applies it."""
    x, y, z = (float(t) for t in euler_rad)
    cx, sx, cy, sy, cz, sz = math.cos(x), math.sin(x), math.cos(y), math.sin(y), math.cos(z), math.sin(z)
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def matrix_euler_xyz(R) -> tuple[float, float, float]:
    """XYZ Euler angles (radians) of a rotation matrix, the inverse of :func:`euler_xyz_matrix`."""
    R = np.asarray(R, dtype=np.float64)
    sy = -float(np.clip(R[2, 0], -1.0, 1.0))
    y = math.asin(sy)
    if abs(sy) < 1 - 1e-9:
        x = math.atan2(R[2, 1], R[2, 2])
        z = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put the whole turn in z
        x = 0.0
        z = math.atan2(-R[0, 1], R[1, 1])
    return x, y, z


@dataclass(frozen=True)
class Alignment:
    rotation_euler: tuple[float, float, float]  # the Mapping node's new rotation, radians
    image_sun_world: tuple[float, float, float]  # where the image's sun now lies in the world
    turn_deg: float  # counter-clockwise about world Z, seen from above
    elevation_difference_deg: float  # image's sun elevation minus the estimate's (a turn cannot change it)
    azimuth_difference_deg: float  # what remains after the turn (0 up to rounding)


def align_mapping(rotation_euler, image_sun_texture, target_sun_world) -> Alignment:
    """The Mapping-node rotation that turns an environment image about the world's vertical so that its sun
    (``image_sun_texture``, a direction in the texture's frame) lies at the azimuth of ``target_sun_world``.

    The node maps a world direction d to the texture direction R d, so the image's sun is seen at
    R^-1 t. Turning that by Rz(a) needs R' = R Rz(-a), which keeps any tilt the artist gave the node."""
    R = euler_xyz_matrix(rotation_euler)
    t = np.asarray(image_sun_texture, dtype=np.float64)
    t = t / np.linalg.norm(t)
    now = R.T @ t
    el_now, az_now = elevation_azimuth(now)
    el_target, az_target = elevation_azimuth(np.asarray(target_sun_world, dtype=np.float64))
    turn = float(az_now - az_target)  # counter-clockwise turn lowers the clockwise azimuth
    R_new = R @ rotation_z(-turn)
    sun = R_new.T @ t
    el_new, az_new = elevation_azimuth(sun)
    daz = float((az_new - az_target + 180.0) % 360.0 - 180.0)
    return Alignment(matrix_euler_xyz(R_new), tuple(float(x) for x in sun), (turn + 180.0) % 360.0 - 180.0,
                     float(el_new - el_target), daz)


# ---------------------------------------------------------------------------------------- the lamp


def kasten_young_airmass(elevation_deg: float) -> float:
    """Relative optical air mass (Kasten and Young 1989)."""
    el = max(float(elevation_deg), 0.0)
    return 1.0 / (math.sin(math.radians(el)) + 0.50572 * (el + 6.07995) ** -1.6364)


def ineichen_clear_sky(elevation_deg: float, linke_turbidity: float, altitude_m: float = 0.0,
                       dni_extra: float = 1366.1) -> tuple[float, float, float]:
    """(GHI, DNI, DHI) in W/m^2 of the Ineichen-Perez clear-sky model (Ineichen and Perez 2002) as pvlib's
    ``clearsky.ineichen`` computes it (its defaults: no Perez enhancement, the DNI limit), with the
    Kasten-Young air mass scaled to the pressure at ``altitude_m``. The add-on cannot carry pvlib and pandas;
    the tests check this against pvlib."""
    el = float(elevation_deg)
    if el <= 0:
        return 0.0, 0.0, 0.0
    am = kasten_young_airmass(el) * math.exp(-altitude_m / 8434.5)  # absolute air mass (pressure scaled)
    tl = float(linke_turbidity)
    cz = math.sin(math.radians(el))
    fh1, fh2 = math.exp(-altitude_m / 8000.0), math.exp(-altitude_m / 1250.0)
    cg1, cg2 = 5.09e-5 * altitude_m + 0.868, 3.92e-5 * altitude_m + 0.0387
    ghi = cg1 * dni_extra * cz * math.exp(-cg2 * am * (fh1 + fh2 * (tl - 1)))  # without Perez's enhancement
    ghi = max(ghi, 0.0)
    b = 0.664 + 0.163 / fh1
    dni = max(b * dni_extra * math.exp(-0.09 * am * (tl - 1)), 0.0)
    dni_limit = ghi * (1 - (0.1 - 0.2 * math.exp(-tl)) / (0.1 + 0.882 / fh1)) / cz
    dni = min(dni, max(dni_limit, 0.0))
    return ghi, dni, max(ghi - dni * cz, 0.0)


def sun_colour(elevation_deg: float) -> tuple[float, float, float]:
    """A unit-luminance linear RGB sun colour, warmer near the horizon (the training renders' rule)."""
    w = float(np.clip((25.0 - elevation_deg) / 25.0, 0.0, 1.0))
    c = np.array([1.0, 1.0 - 0.22 * w, 1.0 - 0.5 * w])
    return tuple(float(x) for x in c / luminance(c))


def preetham_sky_irradiance(sun_world, turbidity: float) -> float:
    """Horizontal irradiance (luminance) of Blender's PREETHAM sky for this sun, in Blender's units."""
    s = np.asarray(sun_world, dtype=np.float64)
    return float(luminance(sky_irradiance(lambda d: preetham_radiance(d, s, turbidity) * BLENDER_PREETHAM_SCALE,
                                          24, 48)))


@dataclass(frozen=True)
class SunLamp:
    strength: float  # Blender Sun lamp strength: irradiance normal to the sun, in the sky's units
    colour: tuple[float, float, float]
    angle_deg: float  # angular diameter
    direct_to_diffuse: float  # horizontal direct over sky irradiance
    source: str  # where the figures came from, in words


def sun_lamp(sun_world, turbidity: float, sky: dict | None = None) -> SunLamp:
    """The lamp that matches the estimate next to a Blender PREETHAM sky of the same sun and turbidity.

    With the end-to-end model's sky (``sky``: w_sun, w_sky, beta, kappa of Lalonde-Matthews), the ratio of
    the sun lobe's irradiance to the sky's zenith radiance is the model's, and the colour is w_sun's.
    Otherwise the horizontal direct-to-diffuse ratio of a clear sky at that elevation, with the Linke
    turbidity taken equal to the Preetham turbidity, and the training renders' warm-sun colour."""
    s = np.asarray(sun_world, dtype=np.float64)
    s = s / np.linalg.norm(s)
    T = check_turbidity(float(turbidity))
    el = math.degrees(math.asin(float(np.clip(s[2], -1, 1))))
    e_sky = preetham_sky_irradiance(s, T)
    sin_el = max(math.sin(math.radians(el)), 0.05)
    if sky and all(k in sky for k in ("w_sun", "w_sky", "beta", "kappa")):
        w_sun, w_sky = np.asarray(sky["w_sun"], dtype=np.float64), np.asarray(sky["w_sky"], dtype=np.float64)
        zenith = float(luminance(preetham_radiance(np.array([0.0, 0.0, 1.0]), s, T) * BLENDER_PREETHAM_SCALE))
        # the lobe's normal irradiance relative to the sky's zenith radiance, scaled to the created sky
        strength = float(luminance(w_sun)) * lm_sun_solid_angle(float(sky["beta"]), float(sky["kappa"])) \
            * zenith / max(float(luminance(w_sky)), 1e-9)
        colour = w_sun / max(float(luminance(w_sun)), 1e-9)
        gamma_half = float(sky["kappa"]) / math.log(max(float(sky["beta"]) / math.log(2.0), 1.0 + 1e-6))
        angle = float(np.clip(2 * math.degrees(gamma_half), REAL_SUN_DIAMETER_DEG, 5.0))
        return SunLamp(strength, tuple(float(x) for x in colour), angle, strength * sin_el / max(e_sky, 1e-12),
                       "the end-to-end model's Lalonde-Matthews sky")
    _, dni, dhi = ineichen_clear_sky(el, T)
    ratio = dni * sin_el / max(dhi, 1e-9) if dhi > 0 else 0.0
    return SunLamp(ratio * e_sky / sin_el, sun_colour(el), REAL_SUN_DIAMETER_DEG, ratio,
                   f"a clear sky's sun-to-sky ratio at {el:.0f} deg and turbidity {T:.1f} (Ineichen-Perez)")


# ------------------------------------------------------------------------------------ place and time


@dataclass(frozen=True)
class Placement:
    sun_world: tuple[float, float, float]  # the solar position's elevation at the image estimate's azimuth
    north_deg: float  # true north, clockwise from the scene's +Y (what Blender's Sun Position add-on needs)
    elevation_difference_deg: float  # image estimate minus solar position
    solar_elevation_deg: float
    solar_azimuth_deg: float  # clockwise from true north


def place_sun(estimate_sun_world, solar_elevation_deg: float, solar_azimuth_deg: float) -> Placement:
    """Where and when fix the sun's elevation; the image estimate gives its azimuth in the scene, and so the
    scene's north: true north lies at (scene azimuth of the sun) - (true azimuth of the sun)."""
    el, az = elevation_azimuth(np.asarray(estimate_sun_world, dtype=np.float64))
    north = float((az - solar_azimuth_deg) % 360.0)
    sun = sun_vector(solar_elevation_deg, float(az))
    return Placement(tuple(float(x) for x in np.asarray(sun)), north, float(el - solar_elevation_deg),
                     float(solar_elevation_deg), float(solar_azimuth_deg))
