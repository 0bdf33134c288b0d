"""Sampling of sun and sky for datagen (pure numpy).

The sun lamp's strength is tied to the sky: horizontal direct irradiance is ``direct_to_diffuse`` times the
sky's horizontal irradiance. Every sample also records the 11 Lalonde-Matthews parameters of its light
(Sec. 4.2.2): exact for the ``lm`` sky; for Blender's PREETHAM and HOSEK_WILKIE skies w_sky is the zenith
radiance, so that ``w_sky f_P`` reproduces the Preetham sky's luminance distribution.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from estimator.core.geometry import angular_error_deg, sun_vector
from estimator.core.sky import (
    BLENDER_PREETHAM_SCALE,
    LMParams,
    lm_sun_solid_angle,
    luminance,
    preetham_radiance,
    preetham_relative_luminance,
    sky_irradiance,
)


@dataclass(frozen=True)
class Lighting:
    elevation_deg: float
    azimuth_deg: float
    angle_deg: float  # lamp angular diameter
    sun_strength: float  # lamp irradiance (Blender W/m^2) on a surface facing the sun
    sun_color: tuple[float, float, float]
    sky_model: str  # preetham | hosek_wilkie | lm
    turbidity: float
    sky_strength: float
    direct_to_diffuse: float
    lm: LMParams
    sun_visible: bool = True
    clouds: dict | None = None  # coverage, scale, brightness (Blender radiance), offset


    def aerosol_density(self) -> float:
        """Blender's scattering-sky aerosol density for this turbidity (1 at T = 3, a clear day)."""
        return float(np.clip((self.turbidity - 1.5) / 1.5, 0.3, 8.0))

    @property
    def sun_world(self) -> np.ndarray:
        return sun_vector(self.elevation_deg, self.azimuth_deg)

    def meta(self) -> dict:
        return {
            "model": self.sky_model, "turbidity": self.turbidity, "strength": self.sky_strength,
            "sun_elevation_deg": self.elevation_deg, "sun_azimuth_deg": self.azimuth_deg,
            "sun_strength": self.sun_strength, "sun_color": list(self.sun_color), "sun_angle_deg": self.angle_deg,
            "direct_to_diffuse": self.direct_to_diffuse, "sun_visible_to_camera": self.sun_visible,
            "lalonde_matthews": self.lm.as_dict(), "clouds": self.clouds,
        }


def sun_colour(elevation_deg: float, rng: np.random.Generator) -> tuple[float, float, float]:
    """Warmer sun near the horizon, unit luminance."""
    w = float(np.clip((25.0 - elevation_deg) / 25.0, 0.0, 1.0))
    c = np.array([1.0, 1.0 - 0.22 * w, 1.0 - 0.5 * w]) * rng.uniform(0.97, 1.03, 3)
    return tuple(float(x) for x in c / luminance(c))


def sample_sun_direction(sun_cfg, rng, avoid=None, min_separation_deg: float = 25.0) -> tuple[float, float]:
    for _ in range(100):
        low = getattr(sun_cfg, "low_probability", 0.0)
        el = float(rng.uniform(*(sun_cfg.low_elevation_deg if low > 0 and rng.random() < low else sun_cfg.elevation_deg)))
        az = float(rng.uniform(*sun_cfg.azimuth_deg)) % 360.0
        if avoid is None or angular_error_deg(sun_vector(el, az), avoid) >= min_separation_deg:
            return el, az
    return el, az


def sample_lighting(cfg, rng: np.random.Generator, avoid_sun=None) -> Lighting:
    """Draw sun and sky from a :class:`datagen.config.RenderConfig`. ``avoid_sun``: a world direction the
    new sun must stay at least 25 deg away from (the triplet's "different shading")."""
    el, az = sample_sun_direction(cfg.sun, rng, avoid_sun)
    s = sun_vector(el, az)
    T = float(rng.uniform(*cfg.sky.turbidity))
    model = cfg.sky.model if cfg.sky.model != "random" else str(rng.choice(list(cfg.sky.random_models)))
    zenith_rgb = preetham_radiance(np.array([0.0, 0.0, 1.0]), s, T) * BLENDER_PREETHAM_SCALE
    if model == "lm":
        w_sky = np.clip(zenith_rgb * rng.uniform(0.7, 1.3) * rng.uniform(0.9, 1.1, 3), 1e-4, None)

        def sky_fn(d):
            return preetham_relative_luminance(d, s, T)[..., None] * w_sky
    else:
        w_sky = zenith_rgb

        def sky_fn(d):
            return preetham_radiance(d, s, T) * BLENDER_PREETHAM_SCALE
    e_sky = float(luminance(sky_irradiance(sky_fn, 24, 48)))
    ratio = float(rng.uniform(*cfg.sun.direct_to_diffuse))
    strength = ratio * e_sky / max(np.sin(np.radians(el)), 0.05)
    colour = sun_colour(el, rng)
    beta = float(rng.uniform(*cfg.sky.beta))
    kappa = float(rng.uniform(*cfg.sky.kappa))
    w_sun = np.asarray(colour) * strength / lm_sun_solid_angle(beta, kappa)
    k = cfg.sky.strength
    lm = LMParams(el, az, T, tuple(float(x) for x in w_sun), tuple(float(x) * k for x in w_sky), beta, kappa) if k > 0 \
        else LMParams(el, az, T, tuple(float(x) for x in w_sun), (0.0, 0.0, 0.0), beta, kappa)
    clouds = None
    if rng.random() < cfg.sky.cloud_probability:
        clouds = {"coverage": float(rng.uniform(*cfg.sky.cloud_coverage)), "scale": float(rng.uniform(*cfg.sky.cloud_scale)),
                  "brightness": float(rng.uniform(*cfg.sky.cloud_brightness) * e_sky / np.pi * k),
                  "offset": [float(x) for x in rng.uniform(-100, 100, 3)]}
        if cfg.sun.behind_cloud_probability > 0 and rng.random() < cfg.sun.behind_cloud_probability:
            # the sun behind the deck: weak, soft shadows and a dim disc (the lamp and the LM lobe scale together)
            ratio = float(rng.uniform(*cfg.sun.behind_cloud_direct_to_diffuse))
            strength = ratio * e_sky / max(np.sin(np.radians(el)), 0.05)
            w_sun = np.asarray(colour) * strength / lm_sun_solid_angle(beta, kappa)
            lm = replace(lm, w_sun=tuple(float(x) for x in w_sun))
            clouds["sun_behind"] = True
    return Lighting(el, az, float(rng.uniform(*cfg.sun.angle_deg)), float(strength), colour, model, T,
                    float(k), ratio, lm, bool(cfg.sky.sun_visible), clouds)


def equirect_irradiance(img: np.ndarray) -> tuple[float, np.ndarray]:
    """(horizontal irradiance of the luminance, zenith RGB) of an equirectangular sky image laid out as
    :func:`estimator.core.sky.equirect_directions`."""
    h, w = img.shape[:2]
    el = (0.5 - (np.arange(h) + 0.5) / h) * np.pi
    weight = np.maximum(np.sin(el), 0) * np.cos(el) * (np.pi / h) * (2 * np.pi / w)
    e = float(np.sum(luminance(img[..., :3]).sum(axis=1) * weight))
    zenith = img[: max(1, h // 64)].reshape(-1, img.shape[-1])[:, :3].mean(axis=0)
    return e, zenith


def rescale_to_sky(light: Lighting, sky_img: np.ndarray) -> Lighting:
    """The light with its lamp strength (and LM w_sun, w_sky) set from a baked sky image: horizontal direct
    irradiance stays ``direct_to_diffuse`` times the sky's own horizontal irradiance."""
    e_sky, zenith = equirect_irradiance(sky_img)
    e_sky *= light.sky_strength
    strength = light.direct_to_diffuse * e_sky / max(np.sin(np.radians(light.elevation_deg)), 0.05)
    w_sun = np.asarray(light.sun_color) * strength / lm_sun_solid_angle(light.lm.beta, light.lm.kappa)
    w_sky = np.clip(zenith * light.sky_strength, 0.0, None)
    clouds = None if light.clouds is None else {**light.clouds, "brightness": float(
        light.clouds["brightness"] / max(light.lm.w_sky[1], 1e-9) * max(float(w_sky[1]), 1e-9))}
    lm = replace(light.lm, w_sun=tuple(float(x) for x in w_sun), w_sky=tuple(float(x) for x in w_sky))
    return replace(light, sun_strength=float(strength), lm=lm, clouds=clouds)
