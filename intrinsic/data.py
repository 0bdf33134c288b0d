"""Triplets of datagen (``sunlit render --preset primitive|realistic``) as tensors for Chapter 3.

Inputs are the linear EXR images, scaled per triplet by one factor (so that I = A * S still holds across the
three views), or the camera-pipeline sRGB previews (``input: srgb``), since real footage arrives that way. The
reconstruction target is always the scaled linear image: the decomposition is physical. Both are clipped at
``clip`` (4.0: 22 times the mean luminance), like a sensor's white point: the few sunlit highlights above it
would otherwise dominate every MSE term (a pixel at 20 weighs as much as 10 000 pixels at 0.2) with values
the input cannot show. Pixels that are not geometry (sky) are masked out of every image loss, since there
I != A * S.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from estimator import dataset
from estimator.core.crops import resample
from estimator.core.errors import InputError
from estimator.core.sky import luminance
from estimator.exr import read_exr

VIEWS = dataset.TRIPLET_VIEWS


def find_triplets(data_dirs) -> list[Path]:
    out = []
    for d in data_dirs:
        out += dataset.triplets(dataset.require_dataset(d))
    if not out:
        raise InputError(f"--data: no triplets in {', '.join(map(str, data_dirs))}")
    return out


def _chw(a: np.ndarray, size: int) -> np.ndarray:
    h, w = a.shape[:2]
    if (h, w) != (size, size):
        a = resample(a, size, size)
    return np.ascontiguousarray(a.transpose(2, 0, 1), dtype=np.float32)


def load_triplet(folder: Path, size: int, input_kind: str = "linear", clip: float = 4.0) -> dict:
    """Arrays (3 views each) of inputs x, targets I, ground-truth albedo A and shading S, the geometry mask,
    and the sun in each view's camera frame. ``clip`` <= 0 keeps the targets unclipped."""
    from PIL import Image

    views = [folder / v for v in VIEWS]
    imgs = [read_exr(v / "image.exr")[..., :3] for v in views]
    albs = [read_exr(v / "albedo.exr")[..., :3] for v in views]
    shs = [read_exr(v / "shading.exr")[..., :3] for v in views]
    mask = (albs[0].max(axis=-1) > 1e-4)[..., None].astype(np.float32)
    k = exposure_scale(imgs[0], mask[..., 0] > 0)
    hi = clip if clip > 0 else np.inf
    out = {"I": [_chw(np.clip(i * k, 0, hi), size) for i in imgs], "A": [_chw(a, size) for a in albs],
           "S": [_chw(s * k, size) for s in shs], "mask": _chw(mask, size)[:1] > 0.5,
           "sun": [np.asarray(json.loads((v / "meta.json").read_text())["sun_camera"], dtype=np.float32) for v in views]}
    if input_kind == "srgb":
        out["x"] = [_chw(np.asarray(Image.open(v / "image.png").convert("RGB"), dtype=np.float32) / 255.0, size)
                    for v in views]
    else:
        out["x"] = [np.clip(i, 0, input_white(clip)) for i in out["I"]]
    return out


def exposure_scale(linear: np.ndarray, mask: np.ndarray | None = None) -> float:
    """The factor that brings the mean luminance of ``linear`` (over ``mask`` where given) to 0.18."""
    lum = luminance(linear[..., :3])
    if mask is not None and mask.any():
        lum = lum[mask]
    return 0.18 / max(float(lum.mean()), 1e-6)


def input_white(clip: float) -> float:
    """The white point of the linear network input: ``clip``, or 4.0 where the targets are unclipped."""
    return clip if clip > 0 else 4.0


def mirror(item: dict) -> dict:
    """The triplet seen in a mirror (left-right): every image flipped and the sun's camera-frame x negated
    (+X is right). All three views flip together, so the cross-reconstruction pairs stay pixel-aligned."""
    out = {k: [np.ascontiguousarray(a[..., ::-1]) for a in item[k]] for k in ("x", "I", "A", "S")}
    out["mask"] = np.ascontiguousarray(item["mask"][..., ::-1])
    out["sun"] = [s * np.array([-1, 1, 1], dtype=np.float32) for s in item["sun"]]
    return out


def collate(items: list[dict]):
    import torch

    def stack(key, j):
        return torch.from_numpy(np.stack([it[key][j] for it in items]))

    batch = {key: [stack(key, j) for j in range(3)] for key in ("x", "I", "A", "S", "sun")}
    batch["mask"] = torch.from_numpy(np.stack([it["mask"] for it in items])).float()
    return batch
