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


def sinusoidal_encoding(phi_rad, d: int, alpha: float = 1.0) -> np.ndarray:
    """The standard Transformer encoding (Vaswani et al. 2017) of the angle as a position, for the ablation
    of Table 4.6: ``PE(phi, 2i) = sin(phi * alpha / 10000^(2i/d))``, ``PE(phi, 2i+1) = cos(...)``. Not periodic
    in phi for i > 0: 359 deg and 0 deg get different codes."""
    if d <= 0 or d % 2:
        raise InputError(f"positional encoding depth d must be a positive even number, got {d}")
    phi = np.asarray(phi_rad, dtype=np.float64)[..., None]
    scale = alpha / 10000.0 ** (2 * np.arange(d // 2, dtype=np.float64) / d)
    out = np.empty(phi.shape[:-1] + (d,), dtype=np.float64)
    out[..., 0::2] = np.sin(phi * scale)
    out[..., 1::2] = np.cos(phi * scale)
    return out


ENCODINGS = ("cyclic", "sinusoidal", "none")


def stacked_encoding(yaw_rad, crop_h_rad, crop_v_rad, width: int, alpha: float = 1.0,
                     kind: str = "cyclic") -> np.ndarray:
    """The three encodings (camera yaw, crop's horizontal and vertical angular position) stacked to
    ``width`` channels (Sec. 4.2.2); ``width`` must split into three even depths (the last takes the rest).
    ``kind`` picks Eq. 4.13 (``cyclic``), ``sinusoidal`` or ``none`` (zeros) for the ablation."""
    d = (width // 3) // 2 * 2
    d_last = width - 2 * d
    if d <= 0 or d_last % 2:
        raise InputError(f"stacked positional encoding: width {width} does not split into even depths")
    if kind not in ENCODINGS:
        raise InputError(f"positional encoding: unknown kind {kind!r} (choose from {', '.join(ENCODINGS)})")
    if kind == "none":
        return np.zeros(np.shape(yaw_rad) + (width,))
    enc = cyclic_encoding if kind == "cyclic" else sinusoidal_encoding
    return np.concatenate([enc(yaw_rad, d, alpha), enc(crop_h_rad, d, alpha), enc(crop_v_rad, d_last, alpha)],
                          axis=-1)
