"""Footage-like sequences cut from an equirectangular panorama (Sec. 4.3.2): one field of view for the whole
sequence, random yaws, pitch near the horizon, and one camera (pipeline parameters) for all frames, each frame
with its own sensor noise. Used to evaluate on held-back panoramas and to train the end-to-end model."""

from __future__ import annotations

import numpy as np

from .core.crops import perspective_from_equirect
from .core.geometry import camera_pose


def cut_sequence(pano: np.ndarray, rng: np.random.Generator, frames: int, size: tuple[int, int],
                 hfov_range=(50.0, 80.0), pitch_range=(-10.0, 10.0), roll_range=(-2.0, 2.0), pipeline=None,
                 yaw_span_deg: tuple[float, float] | None = None):
    """``frames`` uint8 views of ``size`` (width, height) of a linear panorama; returns (images, poses, hfov).

    Yaws are independent and uniform over the circle, or, with ``yaw_span_deg = (lo, hi)``, drawn within an
    arc of random width in [lo, hi] degrees, in order, like a camera that pans or drives."""
    from estimator.core.camera_pipeline import apply, sample_params

    from .core.camera_pipeline import PipelineConfig

    hfov = float(rng.uniform(*hfov_range))
    params = sample_params(pipeline or PipelineConfig(), rng)
    if yaw_span_deg is None:
        yaws = None
    else:
        span = float(rng.uniform(*yaw_span_deg))
        yaws = float(rng.uniform(0, 360)) + np.sort(rng.uniform(0, span, frames))
    imgs, poses = [], []
    for k in range(frames):
        yaw = float(rng.uniform(0, 360)) if yaws is None else float(yaws[k])
        R = camera_pose(yaw, float(rng.uniform(*pitch_range)), float(rng.uniform(*roll_range)))
        lin = perspective_from_equirect(pano, R, hfov, *size)
        imgs.append(apply(lin, {**params, "noise_seed": int(rng.integers(2**31))}))
        poses.append(R)
    return imgs, poses, hfov
