"""Small real data for tests without Blender: panoramas of the project's Lalonde-Matthews sky over a
textured ground, and perspective sequences cut from them with their poses (docs/formats.md layout)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml
from PIL import Image

from estimator.core.camera_pipeline import linear_to_srgb_u8
from estimator.core.crops import perspective_from_equirect
from estimator.core.geometry import camera_pose, sun_vector
from estimator.core.sky import LMParams, equirect_directions, render_lm
from estimator.exr import write_exr


def panorama(width: int, el: float, az: float, seed: int = 0, params: LMParams | None = None) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = render_lm(width, params or LMParams(el, az, 3.0, w_sun=(3e4, 3e4, 2.8e4)))
    d = equirect_directions(width)
    below = d[..., 2] < 0
    s = sun_vector(el, az)
    shade = 0.2 + 2.0 * max(s[2], 0) * (1 + 0.3 * np.sin(40 * d[..., 0]) * np.cos(40 * d[..., 1]))
    img[below] = (rng.uniform(0.1, 0.3, 3) * shade[below][:, None]).astype(np.float32)
    return img


def pano_dataset(root: Path, n: int, width: int = 128) -> Path:
    root.mkdir(parents=True, exist_ok=True)
    (root / "dataset.yaml").write_text(yaml.safe_dump({"seed": 0, "count": n, "kind": "panorama"}))
    rng = np.random.default_rng(1)
    for i in range(n):
        el, az = float(rng.uniform(10, 70)), float(rng.uniform(0, 360))
        p = LMParams(el, az, float(rng.uniform(2, 6)), tuple(rng.uniform(2e4, 4e4) * np.array([1, 0.97, 0.93])),
                     tuple(rng.uniform(0.3, 0.6) * np.array([0.55, 0.7, 1.0])), float(rng.uniform(60, 200)),
                     float(rng.uniform(0.015, 0.04)))
        d = root / f"pano_{i:06d}"
        d.mkdir()
        write_exr(d / "image.exr", panorama(width, el, az, i, p))
        (d / "meta.json").write_text(json.dumps({"sun_world": sun_vector(el, az).tolist(), "index": i,
                                                 "sky": {"model": "lm", "lalonde_matthews": p.as_dict()}}))
    return root


def sequence(root: Path, frames: int = 4, size=(96, 72), hfov: float = 60.0, el: float = 35.0, az: float = 200.0,
             yaw0: float = 150.0) -> tuple[Path, np.ndarray]:
    """A folder of frames + poses.json (panning camera) under one sun; returns (folder, sun_world)."""
    root.mkdir(parents=True, exist_ok=True)
    pano = panorama(512, el, az)
    entries = []
    for k in range(frames):
        R = camera_pose(yaw0 + 20 * k, 5.0)
        lin = perspective_from_equirect(pano, R, hfov, *size)
        Image.fromarray(linear_to_srgb_u8(lin, 0.3)).save(root / f"frame_{k:02d}.png")
        entries.append({"image": f"frame_{k:02d}.png", "R_world_from_camera": R.tolist()})
    (root / "poses.json").write_text(json.dumps({"hfov_deg": hfov, "frames": entries}))
    return root, sun_vector(el, az)
