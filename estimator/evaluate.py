"""``sunlit eval estimator``: the four-stage estimator on datagen sequences.

Reports the Table 4.3 analogue (single image -> spatial -> spatio-temporal error, with the reduction in %),
the ablation of Fig. 4.11 (single, mean all, mean inliers, mean shift), a naive baseline ("the sun is where the
frame saturates, else a fixed guess"), error statistics and cumulative-error plots.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .aggregate import aggregate
from .crops import resize_to_width
from .errors import InputError
from .footage import load_footage
from .four_stage import estimate_sequence
from .geometry import angular_error_deg, camera_to_world, pixel_direction_camera
from .inference import load_model
from .stats import error_stats, plot_cumulative


def naive_sun(frame: np.ndarray, hfov_deg: float) -> np.ndarray:
    """Naive rule: the centroid of saturated pixels, else 45 deg above the view direction; camera frame."""
    sat = np.all(frame >= 250, axis=-1)
    h, w = sat.shape
    if sat.sum() >= 3:
        ys, xs = np.nonzero(sat)
        return pixel_direction_camera(xs.mean() + 0.5, ys.mean() + 0.5, w, h, hfov_deg)
    return np.array([0.0, np.sin(np.radians(45)), -np.cos(np.radians(45))])


def find_sequences(data_dirs, panorama_every: int = 1) -> list[Path]:
    """Sequence folders (with poses.json) and panorama samples (every ``panorama_every``-th by index)."""
    seqs = []
    for d in data_dirs:
        d = Path(d)
        if not d.is_dir():
            raise InputError(f"--data: {d} is not a folder")
        seqs += sorted(p for p in d.iterdir() if p.is_dir() and (p / "poses.json").is_file())
        seqs += sorted(p for p in d.iterdir() if p.name.startswith("pano_") and (p / "image.exr").is_file()
                       and int(p.name.split("_")[1]) % panorama_every == 0)
    if not seqs:
        raise InputError(f"--data: no sequences or panoramas in {', '.join(map(str, data_dirs))}")
    return seqs


def panorama_sequence(pano_dir: Path, seed: int, frames: int = 8, size=(320, 240)):
    """A footage-like sequence cut from a panorama (Sec. 4.3.2): one FOV, random yaws, pitch within +-10 deg,
    each frame through the camera pipeline. Returns (Footage, truth sun_world)."""
    from datagen.camera_pipeline import apply, sample_params
    from datagen.config import PipelineConfig

    from .crops import perspective_from_equirect
    from .exr import read_exr
    from .footage import Footage
    from .geometry import camera_pose

    meta = json.loads((pano_dir / "meta.json").read_text())
    pano = read_exr(pano_dir / "image.exr")[..., :3]
    rng = np.random.default_rng([seed, int(meta.get("index", 0))])
    hfov = float(rng.uniform(50, 80))
    imgs, poses = [], []
    params = sample_params(PipelineConfig(), rng)  # one camera for the whole sequence
    for _ in range(frames):
        R = camera_pose(float(rng.uniform(0, 360)), float(rng.uniform(-10, 10)), float(rng.uniform(-2, 2)))
        imgs.append(apply(perspective_from_equirect(pano, R, hfov, *size), {**params, "noise_seed": int(rng.integers(2**31))}))
        poses.append(R)
    names = [f"{pano_dir.name}#{k}" for k in range(frames)]
    return Footage(imgs, names, poses, [hfov] * frames, False), np.asarray(meta["sun_world"])


def evaluate_sequences(data_dirs, model_path=None, out_dir="eval-estimator", crops: int = 32, seed: int = 0,
                       progress: bool = True, panorama_every: int = 1) -> dict:
    from tqdm import tqdm

    model = load_model(model_path)
    work_width = int(getattr(model, "card", {}).get("work_width", 160))
    seqs = find_sequences(data_dirs, panorama_every)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    err = {k: [] for k in ("single", "spatial", "spatio-temporal", "mean all", "mean inliers", "mean shift",
                           "naive (frame)", "naive (sequence)")}
    per_seq = []
    t_net = t_agg = 0.0
    for s in tqdm(seqs, desc="eval sequences", unit="seq", disable=not progress):
        if s.name.startswith("pano_"):
            fo, truth = panorama_sequence(s, seed)
            fo.frames = [resize_to_width(f, work_width) for f in fo.frames]
            poses = {"path": "panorama"}
        else:
            poses = json.loads((s / "poses.json").read_text())
            truth = np.asarray(poses["sun_world"])
            fo = load_footage(s, s / "poses.json", work_width=work_width, warn=lambda m: None)
        res = estimate_sequence(fo, model, crops, seed)
        t_net += res.timings["network_s"]
        t_agg += res.timings["aggregation_s"]
        naive = []
        for f, fr, R, hf in zip(res.frames, fo.frames, fo.poses, fo.hfovs):
            err["single"] += list(angular_error_deg(f.crops_world, truth[None]))
            err["spatial"].append(float(angular_error_deg(f.sun_world, truth)))
            a = aggregate(f.crops_world, seed=seed)
            err["mean all"].append(float(angular_error_deg(a.mean_all, truth)))
            err["mean inliers"].append(float(angular_error_deg(a.mean_inliers, truth)))
            err["mean shift"].append(float(angular_error_deg(a.direction, truth)))
            nv = camera_to_world(naive_sun(fr, hf), R)
            naive.append(nv)
            err["naive (frame)"].append(float(angular_error_deg(nv, truth)))
        nseq = np.mean(naive, axis=0)
        err["naive (sequence)"].append(float(angular_error_deg(nseq, truth)))
        e = float(angular_error_deg(res.sun_world, truth))
        err["spatio-temporal"].append(e)
        per_seq.append({"sequence": s.name, "error_deg": e, "spread_deg": res.spread_deg,
                        "path": poses.get("path"), "frames": len(res.frames)})
    stats = {k: error_stats(v).as_dict() for k, v in err.items()}
    single, spatial, st = (stats[k]["median"] for k in ("single", "spatial", "spatio-temporal"))
    kinds = sorted({p["path"] for p in per_seq})
    lines = [f"four-stage estimator on {len(seqs)} sequences ({', '.join(kinds)}) ({sum(p['frames'] for p in per_seq)} frames, "
             f"{crops} crops per frame), model {getattr(model, 'name', model_path)}",
             "", "Table 4.3 analogue (median angular error, degrees):",
             f"  single image {single:6.2f} | spatial {spatial:6.2f} (reduction {100 * (single - spatial) / single:.1f} %)"
             f" | spatio-temporal {st:6.2f} (reduction {100 * (single - st) / single:.1f} %)",
             "", "statistics:"]
    for k in err:
        lines.append("  " + error_stats(err[k]).row(k))
    nb = stats["naive (sequence)"]["median"]
    lines += ["", f"naive baseline per sequence: median {nb:.2f} deg; estimator / naive = {st / max(nb, 1e-9):.2f}",
              f"time: network {1000 * t_net / len(seqs):.0f} ms and aggregation {1000 * t_agg / len(seqs):.0f} ms "
              f"per sequence"]
    plot_cumulative({k: np.asarray(err[k]) for k in ("single", "spatial", "spatio-temporal", "naive (sequence)")},
                    out / "cumulative_error.png", "Four-stage estimator: cumulative angular error")
    plot_cumulative({k: np.asarray(err[k]) for k in ("single", "mean all", "mean inliers", "mean shift")},
                    out / "ablation.png", "Spatial aggregation ablation (Fig. 4.11)")
    lines.append(f"plots: {out / 'cumulative_error.png'}, {out / 'ablation.png'}; report: {out / 'report.json'}")
    report = {"stats": stats, "sequences": per_seq, "crops_per_frame": crops, "seed": seed,
              "timing": {"network_ms_per_sequence": 1000 * t_net / len(seqs),
                         "aggregation_ms_per_sequence": 1000 * t_agg / len(seqs)},
              "model": str(model_path or getattr(model, "path", "")), "evaluated": time.strftime("%Y-%m-%d %H:%M")}
    (out / "report.json").write_text(json.dumps(report, indent=2))
    report["text"] = "\n".join(lines)
    (out / "report.txt").write_text(report["text"] + "\n")
    return report
