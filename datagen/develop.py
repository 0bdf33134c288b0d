"""``sunlit render CONFIG --develop DIR``: develop a dataset's linear renders again through another camera
pipeline, without Blender. Rendering is the scarce resource; a new camera (tone curves, lens glare,
vignetting, noise) costs seconds per thousand views this way.

Only the ``pipeline`` section of CONFIG may differ from the dataset's recorded configuration. Every view's
``image.png`` is rewritten from its ``image.exr`` (atomically, one file at a time) and its ``meta.json``
records the new ``camera_pipeline``; ``dataset.yaml`` records the new pipeline and ``developed: true``. Each
sample draws its camera from ``(seed, index)`` alone, one camera per sequence when ``pipeline.per_sequence``,
so developing twice gives the same images; it does not give the images a fresh render with that
configuration would (those draw the camera from the render's own random streams).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from estimator import config as _cfg
from estimator.core.errors import InputError

DEVELOP_STREAM = 7919  # keeps the development's random stream apart from the render's


def _views(sample: Path) -> list[Path]:
    return sorted(p.parent for p in sample.rglob("meta.json") if (p.parent / "image.exr").is_file())


def develop_dataset(cfg, out_dir: str | Path, progress: bool = True) -> int:
    """Develop every view of ``out_dir`` through ``cfg.pipeline``; returns the number of views."""
    from PIL import Image
    from tqdm import tqdm

    from estimator.core.camera_pipeline import apply, sample_params
    from estimator.dataset import SAMPLE_PREFIX
    from estimator.exr import read_exr

    out_dir = Path(out_dir)
    meta_path = out_dir / "dataset.yaml"
    if not meta_path.is_file():
        raise InputError(f"--develop: {out_dir} holds no dataset.yaml")
    record = _cfg.read_yaml(meta_path)
    new = _cfg.to_dict(cfg)
    old = dict(record.get("config") or {})
    for key in sorted(set(old) | set(new)):
        if key != "pipeline" and old.get(key) != new.get(key):
            raise InputError(
                f"--develop: config section '{key}' differs from {meta_path}; only 'pipeline' may"
            )
    prefix = SAMPLE_PREFIX[record.get("kind", cfg.output.kind)]
    samples = sorted(p for p in out_dir.iterdir() if p.is_dir() and p.name.startswith(prefix))
    seed = int(record.get("seed", 0))
    n = 0
    for sample in tqdm(samples, desc="develop", unit="sample", disable=not progress):
        index = int(sample.name.split("_")[-1])
        rng = np.random.default_rng([seed, index, DEVELOP_STREAM])
        shot = sample_params(cfg.pipeline, rng) if cfg.pipeline.per_sequence else None
        for view in _views(sample):
            meta = json.loads((view / "meta.json").read_text())
            params = sample_params(cfg.pipeline, rng)
            if shot is not None:
                params = {**shot, "noise_seed": params["noise_seed"]}
            png = apply(read_exr(view / "image.exr")[..., :3], params)
            tmp = view / ".image.png.tmp"
            Image.fromarray(png).save(tmp, format="PNG")
            os.replace(tmp, view / "image.png")
            meta["camera_pipeline"] = params
            tmpj = view / ".meta.json.tmp"
            tmpj.write_text(json.dumps(meta, indent=2))
            os.replace(tmpj, view / "meta.json")
            n += 1
    record["config"] = {**old, "pipeline": new["pipeline"]}
    record["developed"] = True
    tmp = meta_path.with_suffix(".yaml.tmp")
    tmp.write_text(_cfg.dump_yaml(record))
    os.replace(tmp, meta_path)
    return n
