"""Sub-images (Sec. 4.2.1): random crops of a frame with their angular position in the camera, and
perspective views cut from equirectangular panoramas (the SUN360 protocol of Sec. 4.3).

Each crop gets a *virtual camera*: the frame's camera turned so that it looks through the crop's centre,
``R_camera_from_crop``. The network predicts the sun in that crop frame; ``R_camera_from_crop @ v`` takes the
prediction back to the frame's camera (and ``R_world_from_camera @`` that to the world).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .defaults import CROPS_PER_FRAME, WORK_WIDTH  # noqa: F401  (re-exported)
from .errors import InputError
from .geometry import camera_pose, rotation_x, rotation_y


@dataclass(frozen=True)
class Crop:
    box: tuple[int, int, int, int]  # left, top, right, bottom in pixels of the (working) frame
    h_angle_deg: float  # horizontal angle of the crop centre, + to the right of the optical axis
    v_angle_deg: float  # vertical angle of the crop centre, + above the optical axis
    hfov_deg: float  # horizontal field of view of the crop
    R_camera_from_crop: np.ndarray


def crop_rotation(h_angle_deg: float, v_angle_deg: float) -> np.ndarray:
    """Rotation that turns the camera's -Z towards the direction ``h`` degrees right and ``v`` degrees up."""
    return rotation_y(-h_angle_deg) @ rotation_x(v_angle_deg)


def _resample_weights(n_in: int, n_out: int, start: float, stop: float) -> np.ndarray:
    """(n_out, n_in) weights resampling the input interval [start, stop) (pixel edges at integers) to n_out
    pixels with a triangle kernel widened by the scale when shrinking (antialiased, as PIL's BILINEAR)."""
    scale = (stop - start) / n_out
    support = max(scale, 1.0)
    centres = start + (np.arange(n_out) + 0.5) * scale
    x = np.arange(n_in) + 0.5
    w = np.clip(1.0 - np.abs(x[None, :] - centres[:, None]) / support, 0.0, None)
    s = w.sum(axis=1, keepdims=True)
    empty = s[:, 0] <= 0
    if empty.any():  # centre outside the image: nearest edge pixel
        w[empty, np.clip(np.floor(centres[empty]).astype(int), 0, n_in - 1)] = 1.0
        s = w.sum(axis=1, keepdims=True)
    return w / s


def resample(image: np.ndarray, out_w: int, out_h: int, box=None) -> np.ndarray:
    """Resample ``box`` (left, top, right, bottom; default the whole image) of an (H, W, C) image to
    (out_h, out_w, C) float32. Pure numpy, so the CLI, training and the Blender add-on cut identical crops."""
    h, w = image.shape[:2]
    x0, y0, x1, y1 = box if box is not None else (0, 0, w, h)
    wy = _resample_weights(h, out_h, y0, y1).astype(np.float32)
    wx = _resample_weights(w, out_w, x0, x1).astype(np.float32)
    rows = np.nonzero(wy.any(axis=0))[0]
    cols = np.nonzero(wx.any(axis=0))[0]
    sub = image[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1].astype(np.float32)
    tmp = np.tensordot(wy[:, rows[0]:rows[-1] + 1], sub, axes=(1, 0))  # (out_h, w', C)
    return np.tensordot(tmp, wx[:, cols[0]:cols[-1] + 1], axes=(1, 1)).transpose(0, 2, 1)


def srgb_encode(linear):
    """The sRGB transfer function (IEC 61966-2-1) of linear values, clipped to [0, 1] first."""
    x = np.clip(np.asarray(linear), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(encoded):
    """Linear values of sRGB-encoded ones in [0, 1] (the inverse of :func:`srgb_encode`)."""
    c = np.asarray(encoded)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


_SRGB_U8: np.ndarray | None = None


def srgb_decode_u8(frame: np.ndarray) -> np.ndarray:
    """``srgb_decode(frame / 255.0)`` of an 8-bit image (float64), the same values read from a table of the 256
    codes instead of a power per pixel; other dtypes are decoded directly."""
    global _SRGB_U8
    frame = np.asarray(frame)
    if frame.dtype != np.uint8:
        return srgb_decode(frame.astype(np.float64) / 255.0)
    if _SRGB_U8 is None:
        _SRGB_U8 = srgb_decode(np.arange(256, dtype=np.float64) / 255.0)
    return _SRGB_U8[frame]


def resize_to_width(frame: np.ndarray, width: int) -> np.ndarray:
    """Downscale (never upscale) an (H, W, 3) uint8 frame to ``width`` pixels wide, antialiased."""
    h, w = frame.shape[:2]
    if w <= width:
        return frame
    out = resample(frame, width, max(1, round(h * width / w)))
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


MIN_CROP_PX = 16  # the smallest crop the networks read
CROP_FRACTION = (0.35, 0.7)  # a crop's side as a fraction of the frame's shorter side
MIN_FRAME_SIDE_PX = int(np.ceil(MIN_CROP_PX / CROP_FRACTION[0]))  # a frame's shorter side, at working width


def sample_crops(frame_shape: tuple[int, int], hfov_deg: float, n: int, rng: np.random.Generator,
                 size_frac=CROP_FRACTION, min_pixels: int = MIN_CROP_PX) -> list[Crop]:
    """``n`` random square crops of varied position and size (a fraction of the frame's shorter side)."""
    h, w = frame_shape
    side_min = min(h, w)
    if side_min * size_frac[0] < min_pixels:
        need = int(np.ceil(min_pixels / size_frac[0]))
        raise InputError(f"a frame of {w}x{h} pixels (as read, at most the working width) is too small to "
                         f"read: its shorter side needs at least {need} px (a crop of {min_pixels} px is "
                         f"{size_frac[0]:.0%} of it)")
    f = 0.5 * w / np.tan(np.radians(hfov_deg) / 2)
    crops = []
    for _ in range(n):
        s = int(round(rng.uniform(*size_frac) * side_min))
        x0 = int(rng.integers(0, w - s + 1))
        y0 = int(rng.integers(0, h - s + 1))
        cx, cy = x0 + s / 2 - w / 2, y0 + s / 2 - h / 2
        ha = float(np.degrees(np.arctan2(cx, f)))
        va = float(np.degrees(np.arctan2(-cy, np.hypot(f, cx))))
        crops.append(Crop((x0, y0, x0 + s, y0 + s), ha, va, float(np.degrees(2 * np.arctan(s / 2 / f))),
                          crop_rotation(ha, va)))
    return crops


def cut_crops(frame: np.ndarray, crops: list[Crop], size: int) -> np.ndarray:
    """Crops of a uint8 frame resized to ``size`` x ``size`` as float32 NCHW in [0, 1]."""
    out = np.empty((len(crops), 3, size, size), dtype=np.float32)
    for i, c in enumerate(crops):
        out[i] = resample(frame[..., :3], size, size, c.box).transpose(2, 0, 1) / 255.0
    return np.clip(out, 0.0, 1.0)


def perspective_from_equirect(pano: np.ndarray, R_world_from_camera: np.ndarray, hfov_deg: float, width: int,
                              height: int) -> np.ndarray:
    """Pinhole view (H, W, C) of an equirectangular image in the Environment Texture layout
    (:mod:`estimator.core.sky`), bilinear, wrapping horizontally."""
    from .geometry import pixel_direction_camera

    H, W = pano.shape[:2]
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    d = pixel_direction_camera(u, v, width, height, hfov_deg) @ np.asarray(R_world_from_camera).T
    col = (0.5 - np.arctan2(d[..., 1], d[..., 0]) / (2 * np.pi)) * W - 0.5
    row = (0.5 - np.arcsin(np.clip(d[..., 2], -1, 1)) / np.pi) * H - 0.5
    c0 = np.floor(col).astype(np.int64)
    r0 = np.clip(np.floor(row).astype(np.int64), 0, H - 1)
    r1 = np.clip(r0 + 1, 0, H - 1)
    fc = (col - c0)[..., None]
    fr = np.clip(row - np.floor(row), 0, 1)[..., None]
    c0w, c1w = c0 % W, (c0 + 1) % W
    top = pano[r0, c0w] * (1 - fc) + pano[r0, c1w] * fc
    bot = pano[r1, c0w] * (1 - fc) + pano[r1, c1w] * fc
    return (top * (1 - fr) + bot * fr).astype(pano.dtype)


def sample_view(rng: np.random.Generator, hfov_range=(50.0, 80.0), pitch_range=(-10.0, 10.0),
                roll_range=(-2.0, 2.0)) -> tuple[np.ndarray, float]:
    """A random camera for cutting a frame from a panorama: any yaw, pitch near the horizon (Sec. 4.3)."""
    yaw = float(rng.uniform(0, 360))
    pose = camera_pose(yaw, float(rng.uniform(*pitch_range)), float(rng.uniform(*roll_range)))
    return pose, float(rng.uniform(*hfov_range))
