"""Footage-like sequences cut from an equirectangular panorama (Sec. 4.3.2): one field of view for the whole
sequence, random yaws, pitch near the horizon, and one camera (pipeline parameters) for all frames, each frame
with its own sensor noise. Used to evaluate on held-back panoramas and to train the end-to-end model."""

from __future__ import annotations

import numpy as np

from .crops import perspective_from_equirect
from .geometry import camera_pose


def cut_sequence(pano: np.ndarray, rng: np.random.Generator, frames: int, size: tuple[int, int],
                 hfov_range=(50.0, 80.0), pitch_range=(-10.0, 10.0), roll_range=(-2.0, 2.0), pipeline=None):
    """``frames`` uint8 views of ``size`` (width, height) of a linear panorama; returns (images, poses, hfov)."""
    from datagen.camera_pipeline import apply, sample_params
    from datagen.config import PipelineConfig

    hfov = float(rng.uniform(*hfov_range))
    params = sample_params(pipeline or PipelineConfig(), rng)
    imgs, poses = [], []
    for _ in range(frames):
        R = camera_pose(float(rng.uniform(0, 360)), float(rng.uniform(*pitch_range)), float(rng.uniform(*roll_range)))
        lin = perspective_from_equirect(pano, R, hfov, *size)
        imgs.append(apply(lin, {**params, "noise_seed": int(rng.integers(2**31))}))
        poses.append(R)
    return imgs, poses, hfov
