"""What samples and panorama width cost before a training recipe cuts them: panoramas per minute of each
setting, and how much the network's input and the shipped four-stage model's answer change against the
reference setting on the same seeds.

Render the same seeds at each setting first (any recipe; only image.samples / output.panorama_width differ):

    sunlit render REC16x512.yaml --out ref --count 16 --seed 2000
    sunlit render REC8x384.yaml  --out cand --count 16 --seed 2000
    python benchmarks/bench_render_quality.py ref cand [more ...] [--views 12]

For each panorama, ``--views`` perspective frames (the training cut: 50 to 80 deg, 160 px wide, one fixed
camera response) are cut from every setting at the same poses. Printed per setting: the render time per
panorama (timings.json), the PSNR of the frames against the reference's, and the four-stage model's per-view
answer against the reference's answer (median angle) next to its error against the truth. A setting is cheap
in accuracy when its answer moves much less than the model's own error.
"""

import argparse
import json
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from estimator.core.camera_pipeline import apply  # noqa: E402
from estimator.core.crops import perspective_from_equirect, sample_view  # noqa: E402
from estimator.core.four_stage import predict_crops  # noqa: E402
from estimator.core.geometry import angular_error_deg as angle_deg  # noqa: E402
from estimator.core.inference import load_model  # noqa: E402
from estimator.exr import read_exr  # noqa: E402

RESPONSE = {"exposure_key": 0.16, "white_balance": [1.0, 1.0, 1.0], "tone": "srgb", "blur_sigma_px": 0.0,
            "shot_noise": 0.0, "read_noise": 0.0, "jpeg_quality": 95, "noise_seed": 0, "vignette": 0.0, "bloom": 0.0}


def frames_of(folder: Path, views: int, seed: int):
    """{pano name: [(frame uint8, hfov, R_world_from_camera, sun_world)]}, poses from (seed, pano index)."""
    out = {}
    for p in sorted(folder.glob("pano_*")):
        meta = json.loads((p / "meta.json").read_text())
        pano = read_exr(p / "image.exr")[..., :3].astype(np.float32)
        rng = np.random.default_rng([seed, int(p.name.split("_")[1])])
        rows = []
        for _ in range(views):
            R, hfov = sample_view(rng)
            lin = perspective_from_equirect(pano, R, hfov, 160, 107)
            rows.append((apply(lin, RESPONSE), hfov, R, np.asarray(meta["sun_world"])))
        out[p.name] = rows
    return out


def seconds_per_pano(folder: Path) -> float:
    t = [json.loads((p / "timings.json").read_text())["render_call_s"] for p in folder.glob("pano_*/")
         if (p / "timings.json").is_file()]
    return float(np.mean(t)) if t else float("nan")


def answers(rows, model, seed: int):
    rng = np.random.default_rng(seed)
    out = []
    for frame, hfov, R, _ in rows:
        d = predict_crops(model, frame, hfov, 16, rng).mean(axis=0)
        out.append(R @ (d / np.linalg.norm(d)))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("reference")
    ap.add_argument("candidates", nargs="+")
    ap.add_argument("--views", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    model = load_model()
    ref = frames_of(Path(a.reference), a.views, a.seed)
    ref_ans = {k: answers(v, model, a.seed) for k, v in ref.items()}
    ref_err = [angle_deg(d, r[3]) for k in ref for d, r in zip(ref_ans[k], ref[k])]
    t_ref = seconds_per_pano(Path(a.reference))
    print(f"{'setting':24s} {'s/pano':>7s} {'pano/min':>8s} {'speed-up':>8s} {'PSNR dB':>8s} "
          f"{'answer moved':>12s} {'error vs truth':>14s}")
    print(f"{Path(a.reference).name:24s} {t_ref:7.2f} {60 / t_ref:8.1f} {1.0:8.2f} {'ref':>8s} {'ref':>12s} "
          f"{np.median(ref_err):13.1f}")
    for c in a.candidates:
        cand = frames_of(Path(c), a.views, a.seed)
        shared = sorted(set(cand) & set(ref))
        psnr, moved, err = [], [], []
        for k in shared:
            ans = answers(cand[k], model, a.seed)
            for (fr, _, _, sun), (fr0, *_), d, d0 in zip(cand[k], ref[k], ans, ref_ans[k]):
                mse = np.mean((fr.astype(np.float64) - fr0.astype(np.float64)) ** 2)
                psnr.append(10 * np.log10(255.0 ** 2 / max(mse, 1e-9)))
                moved.append(float(angle_deg(d, d0)))
                err.append(angle_deg(d, sun))
        t = seconds_per_pano(Path(c))
        print(f"{Path(c).name:24s} {t:7.2f} {60 / t:8.1f} {t_ref / t:8.2f} {np.median(psnr):8.1f} "
              f"{np.median(moved):11.1f}° {np.median(err):13.1f}°")


if __name__ == "__main__":
    main()
