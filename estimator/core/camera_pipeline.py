"""Camera pipeline for the sRGB preview (``image.png``): white balance, automatic exposure, lens glare (bloom),
vignetting, blur, sensor noise, tone curve, highlight clipping, 8-bit quantisation and JPEG compression, all
randomised and recorded.

The linear EXR passes stay clean; only the preview goes through this. Real footage arrives this way, so the
estimators can train on it (the domain gap is the main enemy).
"""

from __future__ import annotations

import io
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter

from .crops import srgb_encode
from .sky import luminance

Range = tuple[float, float]


@dataclass(frozen=True)
class PipelineConfig:
    """Camera pipeline of the sRGB preview (image.png). The EXR passes stay clean."""

    enabled: bool = True
    exposure_key: Range = (0.10, 0.22)  # mean log-luminance maps to this linear grey
    white_balance: Range = (0.92, 1.08)  # per-channel gain jitter
    tone: tuple[str, ...] = ("srgb", "filmic", "reinhard")  # also: gamma, log, aces
    vignette: Range = (0.0, 0.0)  # light fall-off at the corners, as a fraction
    bloom: Range = (0.0, 0.0)  # fraction of the light that lens glare spreads (0.005 to 0.03 is a real lens)
    per_sequence: bool = False  # sequences: one camera response for all frames (each keeps its own noise)
    blur_sigma_px: Range = (0.0, 0.8)
    shot_noise: Range = (0.0, 0.01)
    read_noise: Range = (0.0, 0.004)
    jpeg_quality: tuple[int, int] = (60, 95)


def sample_params(cfg, rng: np.random.Generator) -> dict:
    return {
        "exposure_key": float(rng.uniform(*cfg.exposure_key)),
        "white_balance": [float(x) for x in rng.uniform(*cfg.white_balance, 3)],
        "tone": str(rng.choice(list(cfg.tone))),
        "blur_sigma_px": float(rng.uniform(*cfg.blur_sigma_px)),
        "shot_noise": float(rng.uniform(*cfg.shot_noise)),
        "read_noise": float(rng.uniform(*cfg.read_noise)),
        "jpeg_quality": int(rng.integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1)),
        "noise_seed": int(rng.integers(2**31)),
        "vignette": float(rng.uniform(*cfg.vignette)),  # drawn last: older datasets keep their other draws
        "bloom": float(rng.uniform(*cfg.bloom)),
    }


def _filmic(x):
    """Hable's filmic curve, white point 11.2, then sRGB encoding."""
    a, b, c, d, e, f = 0.15, 0.50, 0.10, 0.20, 0.02, 0.30

    def h(v):
        return (v * (a * v + c * b) + d * e) / (v * (a * v + b) + d * f) - e / f

    return srgb_encode(h(2.0 * x) / h(11.2))


def _reinhard(x):
    return srgb_encode(x * (1 + x / 16.0) / (1 + x))


def _gamma(x):
    """A plain 1/2.2 power, without sRGB's linear toe."""
    return np.clip(x, 0.0, 1.0) ** (1 / 2.2)


def _log(x):
    """A flat log encoding as log-profile footage shows it ungraded: 0.18 maps to about 0.42, 8 to 1."""
    return np.clip(np.log10(1 + 40 * np.maximum(x, 0)) / np.log10(1 + 40 * 8.0), 0.0, 1.0)


def _aces(x):
    """Narkowicz's fit of the ACES filmic curve, then sRGB encoding."""
    x = np.maximum(x, 0) * 0.6
    return srgb_encode(np.clip(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0, 1))


TONES = {"srgb": srgb_encode, "filmic": _filmic, "reinhard": _reinhard, "gamma": _gamma, "log": _log, "aces": _aces}


def bloom(img: np.ndarray, strength: float) -> np.ndarray:
    """Lens glare: a fraction ``strength`` of every pixel's light spread by a point-spread function with a
    narrow core and a wide tail (three Gaussians of 0.6 %, 2 % and 6 % of the image width), as scattering in
    the lens and on the sensor does. Only very bright sources (the sun) show it: around a disc 1e4 times the
    sky, 1 % of the light clips a halo of several degrees, as real footage does."""
    w = img.shape[1]
    halo = sum(gaussian_filter(img, sigma=(s * w, s * w, 0)) * f for s, f in ((0.006, 0.5), (0.02, 0.3), (0.06, 0.2)))
    return img * (1 - strength) + halo * strength


def apply(linear_rgb: np.ndarray, params: dict) -> np.ndarray:
    """Linear scene-referred (H, W, 3) -> uint8 sRGB (H, W, 3) through the recorded pipeline."""
    rng = np.random.default_rng(params["noise_seed"])
    img = np.nan_to_num(np.asarray(linear_rgb, dtype=np.float64)[..., :3], nan=0.0, posinf=1e4)
    img = np.maximum(img, 0.0) * np.asarray(params["white_balance"])
    lum = luminance(img)
    log_mean = float(np.exp(np.mean(np.log(np.clip(lum, 1e-6, None)))))
    img = img * (params["exposure_key"] / max(log_mean, 1e-8))
    if params.get("bloom", 0.0) > 0:
        img = bloom(img, params["bloom"])
    if params.get("vignette", 0.0) > 0:
        h, w = img.shape[:2]
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = (((xx + 0.5) / w - 0.5) ** 2 + ((yy + 0.5) / h - 0.5) ** 2) / 0.5
        img = img * (1 - params["vignette"] * r2)[..., None]
    if params["blur_sigma_px"] > 0.05:
        img = gaussian_filter(img, sigma=(params["blur_sigma_px"], params["blur_sigma_px"], 0))
    # Poisson-Gaussian sensor noise in linear exposure (approximated as Gaussian with signal-dependent variance)
    var = params["shot_noise"] * np.clip(img, 0, 1) + params["read_noise"] ** 2
    img = img + rng.normal(size=img.shape) * np.sqrt(var)
    out = TONES[params["tone"]](img)  # clips highlights at 1
    u8 = np.clip(np.round(out * 255.0), 0, 255).astype(np.uint8)
    from PIL import Image  # the training side only; the add-on never develops frames

    buf = io.BytesIO()
    Image.fromarray(u8).save(buf, format="JPEG", quality=params["jpeg_quality"])
    buf.seek(0)
    return np.asarray(Image.open(buf).convert("RGB"))


def linear_to_srgb_u8(linear_rgb: np.ndarray, exposure: float = 1.0) -> np.ndarray:
    """Plain preview without the randomised pipeline (for clean pictures)."""
    return np.clip(np.round(srgb_encode(np.asarray(linear_rgb)[..., :3] * exposure) * 255), 0, 255).astype(np.uint8)
