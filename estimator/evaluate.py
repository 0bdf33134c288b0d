"""``sunlit eval estimator``: the four-stage estimator on datagen sequences.

Reports the Table 4.3 analogue (single image -> spatial -> spatio-temporal error, with the reduction in %),
the ablation of Fig. 4.11 (single, mean all, mean inliers, mean shift), a naive baseline ("the sun is where the
frame saturates, else a fixed guess"), error statistics and cumulative-error plots.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np

from . import dataset
from .checkpoints import load_model
from .core.aggregate import aggregate
from .core.crops import resize_to_width
from .core.defaults import CLIP_LEVEL, CROPS_PER_FRAME
from .core.errors import InputError
from .core.four_stage import estimate_sequence
from .core.geometry import angular_error_deg, camera_to_world, pixel_direction_camera, sun_vector
from .core.inference import card_work_width
from .footage import load_footage
from .outputs import PendingOutputs
from .stats import error_stats, plot_cumulative

NAIVE_GUESS = (20.0, 0.0)  # the naive rule's guess without clipped pixels: (elevation, azimuth) in degrees


def naive_sun(frame: np.ndarray, hfov_deg: float) -> np.ndarray | None:
    """The centroid of one frame's clipped pixels (at least 3 at ``CLIP_LEVEL``) as a direction in the camera
    frame, or None where none clip."""
    sat = np.all(np.asarray(frame)[..., :3] >= CLIP_LEVEL, axis=-1)
    h, w = sat.shape
    if sat.sum() < 3:
        return None
    ys, xs = np.nonzero(sat)
    return pixel_direction_camera(xs.mean() + 0.5, ys.mean() + 0.5, w, h, hfov_deg)


def naive_rule(frames, poses, hfovs) -> np.ndarray:
    """The naive baseline of every report ("the sun is where the frames clip, else a fixed guess"): the mean
    over frames of the clipped pixels' centroid, in the world; where no frame clips, ``NAIVE_GUESS`` (20 deg up
    due north). One frame gives the single-image rule."""
    v = [camera_to_world(d, R) for img, R, hf in zip(frames, poses, hfovs) if (d := naive_sun(img, hf)) is not None]
    if not v:
        return sun_vector(*NAIVE_GUESS)
    m = np.mean(v, axis=0)
    return m / np.linalg.norm(m)


def find_sequences(data_dirs, panorama_every: int = 1) -> list[Path]:
    """Sequence folders (with poses.json) and panorama samples (every ``panorama_every``-th by index)."""
    seqs = []
    for d in data_dirs:
        d = Path(d)
        if not d.is_dir():
            raise InputError(f"--data: {d} is not a folder")
        seqs += dataset.sequences(d) + dataset.panoramas(d, panorama_every)
    if not seqs:
        raise InputError(f"--data: no sequences or panoramas in {', '.join(map(str, data_dirs))}")
    return seqs


def panorama_sequence(pano_dir: Path, seed: int, frames: int = 8, size=(320, 240), path: str = "random"):
    """A footage-like sequence cut from a held-back panorama. ``path``: ``random`` views (Sec. 4.3.2,
    :func:`estimator.panoseq.cut_sequence`), or the footage users bring (:func:`estimator.panoseq.cut_path`): a
    continuous ``pan`` with its poses, as a camera solve gives them, or a locked-off ``static`` plate without
    poses, whose truth is then in its own camera frame as the CLI's answer is. Pans and plates see the sun in
    a third of the panoramas (by index). Returns (Footage, truth sun_world, meta); ``meta["sun_in_view"]``
    says whether a frame sees the sun."""
    from .exr import read_exr
    from .footage import Footage
    from .panoseq import cut_path, cut_sequence, sun_in_frame

    meta = json.loads((pano_dir / "meta.json").read_text())
    pano = read_exr(pano_dir / "image.exr")[..., :3]
    index = int(meta.get("index", 0))
    truth = np.asarray(meta["sun_world"], dtype=np.float64)
    names = [f"{pano_dir.name}#{k}" for k in range(frames)]
    if path == "random":
        rng = np.random.default_rng([seed, index])
        imgs, poses, hfov = cut_sequence(pano, rng, frames, size)
        seen = any(sun_in_frame(R, truth, hfov, size[0] / size[1]) for R in poses)
        return Footage(imgs, names, poses, [hfov] * frames, False), truth, {**meta, "sun_in_view": seen}
    rng = np.random.default_rng([seed, index, 1 + ("pan", "static").index(path)])
    imgs, poses, hfov, seen = cut_path(pano, rng, path, frames, size, truth, sun_in_view=index % 3 == 0)
    meta = {**meta, "sun_in_view": seen}
    if path == "static":  # no poses: the world is the camera's own frame
        truth = poses[0].T @ truth
        meta["true_pose"] = poses[0]  # for measuring what the guessed pose costs, never for the estimate
        poses = [np.eye(3)] * frames
    return Footage(imgs, names, poses, [hfov] * frames, path == "static"), truth, meta


class EvalSequence(NamedTuple):
    footage: object
    truth: np.ndarray  # the sun in the footage's world frame
    lm: np.ndarray | None  # the true sky's 9-vector, where known
    kind: str  # the camera path: random views of a panorama ("panorama"), pan, static, or a sequence's path
    sun_in_view: bool  # whether a frame sees the sun
    elevation_deg: float  # the true sun's elevation above the real horizon (a plate's truth is in its camera frame)
    true_pose: np.ndarray | None = None  # a plate's R_world_from_camera, which its footage does not carry


def load_eval_sequence(s: Path, seed: int, work_width: int, path: str | None = None) -> EvalSequence:
    """The footage of a sequence folder or panorama and its truth (``path``: what to cut from a panorama,
    :func:`panorama_sequence`; random views by default)."""
    from .core.e2e import lm_vector

    if s.name.startswith("pano_"):
        fo, truth, meta = panorama_sequence(s, seed, path=path or "random")
        fo.frames = [resize_to_width(f, work_width) for f in fo.frames]
        kind = "panorama" if path is None else path
    else:
        poses = json.loads((s / "poses.json").read_text())
        truth = np.asarray(poses["sun_world"])
        fo = load_footage(s, s / "poses.json", work_width=work_width, warn=lambda m: None)
        meta_path = s / Path(poses["frames"][0]["image"]).parent / "meta.json"
        meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
        meta = {**meta, "sun_in_view": bool(poses.get("sun_in_view", False))}
        kind = poses.get("path") or "sequence"
    lm = (meta.get("sky") or {}).get("lalonde_matthews")
    elevation = float(np.degrees(np.arcsin(np.clip(np.asarray(meta.get("sun_world", truth))[2], -1, 1))))
    return EvalSequence(fo, truth, lm_vector(lm) if lm else None, kind, bool(meta.get("sun_in_view", False)),
                        elevation, meta.get("true_pose"))


_MODELS: dict = {}  # loaded models per (method, path), reused by the tasks a Ray worker process runs


def _models(method: str, model_path):
    key = (method, str(model_path))
    if key not in _MODELS:
        if method == "e2e":
            from .checkpoints import load_e2e_model

            _MODELS[key] = (load_e2e_model(model_path), load_model(None))
        else:
            _MODELS[key] = (load_model(model_path),)
    return _MODELS[key]


def _four_stage_one(s: Path, model, crops: int, seed: int) -> dict:
    """Everything the four-stage report needs from one sequence."""
    work_width = card_work_width(model)
    fo, truth, _, path_kind = load_eval_sequence(s, seed, work_width)[:4]
    res = estimate_sequence(fo, model, crops, seed)
    err = {k: [] for k in FOUR_STAGE_KEYS}
    for f, fr, R, hf in zip(res.frames, fo.frames, fo.poses, fo.hfovs):
        err["single"] += list(angular_error_deg(f.crops_world, truth[None]))
        err["spatial"].append(float(angular_error_deg(f.sun_world, truth)))
        a = aggregate(f.crops_world, seed=seed)
        err["mean all"].append(float(angular_error_deg(a.mean_all, truth)))
        err["mean inliers"].append(float(angular_error_deg(a.mean_inliers, truth)))
        err["mean shift"].append(float(angular_error_deg(a.direction, truth)))
        err["naive (frame)"].append(float(angular_error_deg(naive_rule([fr], [R], [hf]), truth)))
    err["naive (sequence)"].append(float(angular_error_deg(naive_rule(fo.frames, fo.poses, fo.hfovs), truth)))
    e = float(angular_error_deg(res.sun_world, truth))
    err["spatio-temporal"].append(e)
    crop_rms = float(np.sqrt(np.mean(angular_error_deg(np.concatenate([f.crops_world for f in res.frames]),
                                                      res.sun_world[None]) ** 2)))
    row = {"sequence": s.name, "error_deg": e, "spread_deg": res.spread_deg, "crop_std_deg": crop_rms,
           "path": path_kind, "frames": len(res.frames)}
    return {"err": err, "row": row, "network_s": res.timings["network_s"],
            "aggregation_s": res.timings["aggregation_s"]}


def _eval_task(method: str, seq: str, model_path, crops: int, seed: int) -> dict:
    """One sequence, in this process or as a Ray task."""
    models = _models(method, model_path)
    if method == "e2e":
        return _e2e_one(Path(seq), *models, seed)
    return _four_stage_one(Path(seq), models[0], crops, seed)


def run_sequences(method: str, seqs: list[Path], model_path, crops: int, seed: int, progress: bool,
                  ray_address: str | None = None) -> list[dict]:
    """Per-sequence results in the order of ``seqs``: here, or one Ray task per sequence with ``ray_address``."""
    from tqdm import tqdm

    desc = f"eval sequences ({method})"
    if ray_address is None:
        return [_eval_task(method, str(s), model_path, crops, seed)
                for s in tqdm(seqs, desc=desc, unit="seq", disable=not progress)]
    from .raytools import init_ray, wait_all

    ray = init_ray(ray_address)
    task = ray.remote(_eval_task).options(num_cpus=1, max_retries=3)
    mp = str(Path(model_path).resolve()) if model_path else None
    refs = [task.remote(method, str(Path(s).resolve()), mp, crops, seed) for s in seqs]
    with tqdm(total=len(seqs), desc=desc + " on Ray", unit="seq", disable=not progress) as bar:
        return wait_all(ray, refs, bar)


FOUR_STAGE_KEYS = ("single", "spatial", "spatio-temporal", "mean all", "mean inliers", "mean shift",
                   "naive (frame)", "naive (sequence)")


def evaluate_sequences(data_dirs, model_path=None, out_dir="eval-estimator", crops: int = CROPS_PER_FRAME, seed: int = 0,
                       progress: bool = True, panorama_every: int = 1, method: str = "four-stage",
                       ray_address: str | None = None) -> dict:
    """The report of ``sunlit eval estimator``; with ``ray_address`` the sequences run as Ray tasks (the
    figures are the same: every sequence is evaluated from its own seed)."""
    if method == "e2e":
        return evaluate_sequences_e2e(data_dirs, model_path, out_dir, seed, progress, panorama_every, ray_address)
    model = _models("four-stage", model_path)[0]
    seqs = find_sequences(data_dirs, panorama_every)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = run_sequences("four-stage", seqs, model_path, crops, seed, progress, ray_address)
    err = {k: [x for r in results for x in r["err"][k]] for k in FOUR_STAGE_KEYS}
    per_seq = [r["row"] for r in results]
    t_net = sum(r["network_s"] for r in results)
    t_agg = sum(r["aggregation_s"] for r in results)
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
    lines.append(f"plots: {out / 'cumulative_error.png'}, {out / 'ablation.png'}; report: {out / 'report.json'}")
    report = {"stats": stats, "sequences": per_seq, "crops_per_frame": crops, "seed": seed,
              "timing": {"network_ms_per_sequence": 1000 * t_net / len(seqs),
                         "aggregation_ms_per_sequence": 1000 * t_agg / len(seqs)},
              "model": str(model_path or getattr(model, "path", "")), "evaluated": time.strftime("%Y-%m-%d %H:%M")}
    report["text"] = "\n".join(lines)
    with PendingOutputs() as pending:  # the report's files land together, or none does
        put = pending.in_folder(out)
        plot_cumulative({k: np.asarray(err[k]) for k in ("single", "spatial", "spatio-temporal", "naive (sequence)")},
                        put("cumulative_error.png"), "Four-stage estimator: cumulative angular error")
        plot_cumulative({k: np.asarray(err[k]) for k in ("single", "mean all", "mean inliers", "mean shift")},
                        put("ablation.png"), "Spatial aggregation ablation (Fig. 4.11)")
        put("report.json").write_text(json.dumps({k: v for k, v in report.items() if k != "text"}, indent=2))
        put("report.txt").write_text(report["text"] + "\n")
        pending.commit()
    return report


def plot_sky_pairs(pairs, out: Path, size: int = 96) -> Path:
    """Fig. 4.16 analogue: predicted and true Lalonde-Matthews hemispheres side by side, one row per sequence,
    each pair tone-mapped with the same exposure (the true sky's 95th percentile)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .core.sky import render_lm_hemisphere
    from .plots import save_figure

    fig, axes = plt.subplots(len(pairs), 2, figsize=(4.2, 2.1 * len(pairs)), squeeze=False)
    for row, (name, pred, true) in enumerate(pairs):
        imgs = [render_lm_hemisphere(size, p) for p in (pred, true)]
        scale = max(float(np.percentile(imgs[1], 95)), 1e-9)
        for col, (img, label) in enumerate(zip(imgs, ("estimated", "true"))):
            ax = axes[row, col]
            ax.imshow(np.clip(img / scale, 0, 1) ** (1 / 2.2))
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                ax.set_title(label, fontsize=9)
        axes[row, 0].set_ylabel(name, fontsize=7)
    fig.suptitle("Lalonde-Matthews sky, zenith at the centre, north up", fontsize=8)
    return save_figure(fig, out)


E2E_KEYS = ("e2e token", "e2e sequence", "four-stage crop", "four-stage sequence")


def _e2e_one(s: Path, model, baseline, seed: int) -> dict:
    """Everything the e2e report needs from one sequence, with the four-stage baseline on the same footage."""
    from .core.e2e import estimate_sequence_e2e, sky_block
    from .core.four_stage import estimate_sequence as estimate_four_stage

    ang = angular_error_deg
    fo, truth, lm_true, path_kind = load_eval_sequence(s, seed, model.work_width)[:4]
    res = estimate_sequence_e2e(fo, model, seed)
    tok = np.concatenate([f.crops_world for f in res.frames])
    e = float(ang(res.sun_world, truth))
    base_width = card_work_width(baseline)
    fo_b = fo if base_width == model.work_width else load_eval_sequence(s, seed, base_width)[0]
    rb = estimate_four_stage(fo_b, baseline, CROPS_PER_FRAME, seed)
    crops_b = np.concatenate([f.crops_world for f in rb.frames])
    eb = float(ang(rb.sun_world, truth))
    std_fs = float(np.sqrt(np.mean(ang(crops_b, rb.sun_world[None]) ** 2)))
    err = {"e2e token": list(ang(tok, truth[None])), "e2e sequence": [e],
           "four-stage crop": list(ang(crops_b, truth[None])), "four-stage sequence": [eb]}
    row = {"sequence": s.name, "path": path_kind, "error_deg": e, "token_std_deg": res.token_std_deg,
           "four_stage_error_deg": eb, "four_stage_crop_std_deg": std_fs, "sky": res.sky}
    out = {"err": err, "row": row, "std_e2e": res.token_std_deg, "std_fs": std_fs,
           "network_s": res.timings["network_s"], "sun_world": res.sun_world, "truth": truth}
    if lm_true is not None:
        row["sky_true"] = sky_block(lm_true)
        out["z_err"] = res.params_normalised - model.codec.encode(lm_true)
        out["raw"] = (np.asarray([*res.sky["w_sun"], *res.sky["w_sky"], res.sky["beta"], res.sky["kappa"],
                                  res.sky["turbidity"]]), lm_true)
    return out


def evaluate_sequences_e2e(data_dirs, model_path=None, out_dir="eval-estimator", seed: int = 0,
                           progress: bool = True, panorama_every: int = 1, ray_address: str | None = None,
                           sky_pictures: int = 6) -> dict:
    """The end-to-end model on datagen sequences, next to the shipped four-stage estimator on the same footage:
    sun-direction statistics, the per-token spread (Fig. 4.13), the sky-parameter RMSE (Table 4.4) and
    predicted against true sky hemispheres (Fig. 4.16)."""
    from .core.e2e import PARAM_GROUPS, lm_params, sky_block

    model, baseline = _models("e2e", model_path)
    seqs = find_sequences(data_dirs, panorama_every)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results = run_sequences("e2e", seqs, model_path, CROPS_PER_FRAME, seed, progress, ray_address)
    err = {k: [x for r in results for x in r["err"][k]] for k in E2E_KEYS}
    std_e2e, std_fs = [r["std_e2e"] for r in results], [r["std_fs"] for r in results]
    per_seq = [r["row"] for r in results]
    z_err = [r["z_err"] for r in results if "z_err" in r]
    raw = [r["raw"] for r in results if "raw" in r]
    pairs = [(r["row"]["sequence"], lm_params(r["row"]["sky"], r["sun_world"]),
              lm_params(sky_block(r["raw"][1]), r["truth"])) for r in results if "raw" in r][:sky_pictures]
    t_net = sum(r["network_s"] for r in results)
    stats = {k: error_stats(v).as_dict() for k, v in err.items()}
    lines = [f"end-to-end model {model.name} on {len(seqs)} sequences ({model.frames} frames x "
             f"{model.crops_per_frame} crops, {model.posenc} encoding); four-stage baseline {baseline.name} "
             f"({CROPS_PER_FRAME} crops per frame, all frames)", "", "sun direction (degrees):"]
    for k in err:
        lines.append("  " + error_stats(err[k]).row(k))
    m_e2e, m_fs = float(np.mean(std_e2e)), float(np.mean(std_fs))
    lines += ["", f"mean per-sequence standard deviation of the estimates (Fig. 4.13): e2e tokens {m_e2e:.2f} deg, "
                  f"four-stage crops {m_fs:.2f} deg; ratio {m_fs / max(m_e2e, 1e-9):.2f}x"]
    rmse = {}
    if z_err:
        z = np.stack(z_err)
        rmse["normalised"] = {g: float(np.sqrt(np.mean(z[:, sl] ** 2))) for g, sl in PARAM_GROUPS.items()}
        pr, tr = np.stack([r[0] for r in raw]), np.stack([r[1] for r in raw])
        rmse["natural"] = {"w_sun_log": float(np.sqrt(np.mean(np.log(pr[:, 0:3] / tr[:, 0:3]) ** 2))),
                           "w_sky_log": float(np.sqrt(np.mean(np.log(pr[:, 3:6] / tr[:, 3:6]) ** 2))),
                           "beta": float(np.sqrt(np.mean((pr[:, 6] - tr[:, 6]) ** 2))),
                           "kappa": float(np.sqrt(np.mean((pr[:, 7] - tr[:, 7]) ** 2))),
                           "turbidity": float(np.sqrt(np.mean((pr[:, 8] - tr[:, 8]) ** 2)))}
        # what predicting the training mean would score, for scale
        rmse["normalised_mean_predictor"] = {g: float(np.sqrt(np.mean(np.stack(
            [model.codec.encode(t) for t in tr])[:, sl] ** 2))) for g, sl in PARAM_GROUPS.items()}
        lines += ["", f"sky parameters on {len(z)} sequences with Lalonde-Matthews truth (Table 4.4 analogue):",
                  "  RMSE, normalised units:   " + "  ".join(f"{g} {v:.3f}" for g, v in rmse["normalised"].items()),
                  "  (training-mean guess):    " + "  ".join(f"{g} {v:.3f}" for g, v in
                                                            rmse["normalised_mean_predictor"].items()),
                  "  RMSE, natural units:      " + "  ".join(f"{g} {v:.4g}" for g, v in rmse["natural"].items())]
    lines.append(f"time: network {1000 * t_net / len(seqs):.0f} ms per sequence")
    lines.append(f"plots: {out / 'cumulative_error.png'}" + (f", {out / 'sky_hemispheres.png'}" if z_err else "")
                 + f"; report: {out / 'report.json'}")
    report = {"method": "e2e", "stats": stats, "token_std_deg": m_e2e, "four_stage_crop_std_deg": m_fs,
              "sky_rmse": rmse, "sequences": per_seq, "seed": seed, "model": str(model_path or model.path),
              "timing": {"network_ms_per_sequence": 1000 * t_net / len(seqs)},
              "evaluated": time.strftime("%Y-%m-%d %H:%M")}
    report["text"] = "\n".join(lines)
    with PendingOutputs() as pending:  # the report's files land together, or none does
        put = pending.in_folder(out)
        if z_err:
            plot_sky_pairs(pairs, put("sky_hemispheres.png"))
        plot_cumulative({k: np.asarray(v) for k, v in err.items()}, put("cumulative_error.png"),
                        "End-to-end against four-stage: cumulative angular error")
        put("report.json").write_text(json.dumps({k: v for k, v in report.items() if k != "text"}, indent=2))
        put("report.txt").write_text(report["text"] + "\n")
        pending.commit()
    return report
