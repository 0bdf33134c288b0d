"""Eq. 4.13, the cyclic positional encoding of angles (Sec. 4.2.2, Orientation-invariant Positional Encoding).

``PE(phi, 2i) = sin(sin(phi) * alpha / 10000^(2i/d))`` and ``PE(phi, 2i+1) = sin(cos(phi) * alpha / 10000^(2i/d))``
for i in [0, d/2). The nested sine makes it periodic in phi; interlacing sin and cos makes it unique.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError


def cyclic_encoding(phi_rad, d: int, alpha: float = 1.0) -> np.ndarray:
    """Encode angle(s) in radians (shape S) as (S..., d) float64. ``d`` must be even."""
    if d <= 0 or d % 2:
        raise InputError(f"positional encoding depth d must be a positive even number, got {d}")
    phi = np.asarray(phi_rad, dtype=np.float64)[..., None]
    i = np.arange(d // 2, dtype=np.float64)
    scale = alpha / 10000.0 ** (2 * i / d)
    out = np.empty(phi.shape[:-1] + (d,), dtype=np.float64)
    out[..., 0::2] = np.sin(np.sin(phi) * scale)
    out[..., 1::2] = np.sin(np.cos(phi) * scale)
    return out


def stacked_encoding(yaw_rad, crop_h_rad, crop_v_rad, width: int, alpha: float = 1.0) -> np.ndarray:
    """The three encodings (camera yaw, crop's horizontal and vertical angular position) stacked to
    ``width`` channels (Sec. 4.2.2); ``width`` must split into three even depths (the last takes the rest)."""
    d = (width // 3) // 2 * 2
    d_last = width - 2 * d
    if d <= 0 or d_last % 2:
        raise InputError(f"stacked positional encoding: width {width} does not split into even depths")
    return np.concatenate([cyclic_encoding(yaw_rad, d, alpha), cyclic_encoding(crop_h_rad, d, alpha),
                           cyclic_encoding(crop_v_rad, d_last, alpha)], axis=-1)
