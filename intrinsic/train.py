"""``sunlit train intrinsic``: Siamese triplet training of the Chapter 3 U-Net (Eq. 3.1 + Eq. 3.2)."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from estimator import config as _cfg
from estimator.errors import InputError
from estimator.training import (CsvLog, EarlyStopping, close_epoch, load_checkpoint, resume_run,
                                save_checkpoint, split_by_index, start_run)

from .data import collate, find_triplets, load_triplet, mirror


@dataclass(frozen=True)
class TrainIntrinsicConfig:
    model: str = "compact"  # paper (288, U-Net), paper-autoencoder (no skips, Sec. 3.5), compact, tiny
    input: Literal["linear", "srgb"] = "linear"
    input_size: int = 0  # 0: the model's own (paper 288, compact 128); else a multiple of 2**depth
    batch_size: int = 4
    lr: float = 1e-3
    epochs: int = 30
    patience: int = 5
    max_minutes: float = 0.0
    w_recon: float = 1.0
    w_light: float = 1.0
    w_supervised: float = 0.0  # > 0 adds MSE against the ground-truth albedo and shading passes
    val_every: int = 10
    clip: float = 4.0  # white point of inputs and reconstruction targets (scaled linear); <= 0: targets unclipped
    flip: float = 0.0  # probability of training on a triplet's mirror image (sun x negated)
    seed: int = 0
    threads: int = 0


PRESETS = {
    "compact": {},
    "paper": {"model": "paper", "batch_size": 8, "lr": 1e-4, "epochs": 24},
    "tiny": {"model": "tiny", "batch_size": 2, "epochs": 2, "flip": 0.5},
}


def load_config(path=None, preset=None) -> TrainIntrinsicConfig:
    if preset and preset not in PRESETS:
        raise InputError(f"--preset: unknown preset {preset!r} (choose from {', '.join(PRESETS)})")
    return _cfg.load(TrainIntrinsicConfig, path, PRESETS.get(preset or "compact", {}))


def masked(t, mask):
    return [x * mask for x in t]


def step_losses(model, batch, cfg: TrainIntrinsicConfig):
    from .losses import total_loss

    outs = [model(x) for x in batch["x"]]  # shared weights: the Siamese branches are one network
    m = batch["mask"]
    A = masked([o[0] for o in outs], m)
    S = masked([o[1] for o in outs], m)
    return total_loss(A, S, masked(batch["I"], m), [o[2] for o in outs], batch["sun"], cfg.w_recon, cfg.w_light,
                      masked(batch["A"], m), masked(batch["S"], m), cfg.w_supervised), outs


def train(cfg: TrainIntrinsicConfig, data_dirs, run_dir, resume=False, progress=True, log=print) -> dict:
    import torch
    from tqdm import tqdm

    from .models import build

    run_dir = start_run(run_dir, resume, "train_intrinsic", cfg, data_dirs, cfg.threads, cfg.seed)
    folders = find_triplets(data_dirs)
    train_f, val_f = split_by_index([(int(f.name.split("_")[1]), f) for f in folders], cfg.val_every)
    model = build(cfg.model, cfg.input_size)
    size = model.cfg.input_size
    data = {f: load_triplet(f, size, cfg.input, cfg.clip) for f in tqdm(folders, desc="load triplets", disable=not progress, leave=False)}
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr)
    state = {"epoch": 0, "train_seconds": 0.0}
    stopper = EarlyStopping(cfg.patience)
    if resume:
        state = resume_run(run_dir, model, opt, stopper)["state"]
    cols = ["epoch", "loss", "recon", "L1", "L2", "L3", "L4", "lighting", "supervised", "val_loss", "val_median_deg",
            "triplets_per_s", "train_seconds"]
    logger = CsvLog(run_dir / "log.csv", cols)

    def validate():
        model.eval()
        tot, errs = [], []
        with torch.no_grad():
            for i in range(0, len(val_f), cfg.batch_size):
                b = collate([data[f] for f in val_f[i:i + cfg.batch_size]])
                terms, outs = step_losses(model, b, cfg)
                tot.append(float(terms["total"]))
                for o, t in zip(outs, b["sun"]):
                    c = (o[2] * t).sum(1) / o[2].norm(dim=1).clamp_min(1e-8)
                    errs += list(torch.rad2deg(torch.arccos(c.clamp(-1, 1))).numpy())
        model.train()
        return float(np.mean(tot)), float(np.median(errs))

    def save(path):
        save_checkpoint(path, {"model": model.state_dict(), "optimizer": opt.state_dict(), "state": state,
                               "early_stopping": stopper.state(), "model_config": cfg.model,
                               "train_config": _cfg.to_dict(cfg)})

    stop = "epochs done"
    try:
        while state["epoch"] < cfg.epochs:
            rng = np.random.default_rng([cfg.seed, state["epoch"]])
            order = [train_f[i] for i in rng.permutation(len(train_f))]
            sums: dict[str, float] = {}
            t0 = time.perf_counter()
            steps = range(0, len(order), cfg.batch_size)
            for i in tqdm(steps, desc=f"epoch {state['epoch'] + 1}/{cfg.epochs}", disable=not progress, leave=False):
                items = [mirror(data[f]) if rng.random() < cfg.flip else data[f] for f in order[i:i + cfg.batch_size]]
                terms, _ = step_losses(model, collate(items), cfg)
                opt.zero_grad(set_to_none=True)
                terms["total"].backward()
                opt.step()
                for k, v in terms.items():
                    sums[k] = sums.get(k, 0.0) + v.item()
            dt = time.perf_counter() - t0
            state["train_seconds"] += dt
            state["epoch"] += 1
            vloss, vmed = validate()
            n = len(steps)
            logger.row(epoch=state["epoch"], loss=sums["total"] / n, recon=sums["recon"] / n,
                       **{k: sums[k] / n for k in ("L1", "L2", "L3", "L4", "lighting")},
                       supervised=sums.get("supervised", 0.0) / n, val_loss=vloss, val_median_deg=vmed,
                       triplets_per_s=len(order) / dt, train_seconds=state["train_seconds"])
            reason = close_epoch(stopper, vloss, save, run_dir, state["train_seconds"], cfg.max_minutes)
            log(f"epoch {state['epoch']}: loss {sums['total'] / n:.4f}, val loss {vloss:.4f}, val sun median {vmed:.1f} deg")
            if reason:
                stop = reason
                break
    finally:
        logger.close()
    summary = {"stop": stop, "best_val_loss": stopper.best, "epochs": state["epoch"], "train_triplets": len(train_f),
               "val_triplets": len(val_f), "train_seconds": state["train_seconds"]}
    if (run_dir / "best.pt").is_file():
        best, _ = load_model(run_dir / "best.pt")
        summary["onnx_max_abs_diff"] = export_onnx(best, run_dir / "model.onnx")
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    log(f"{stop}; best validation loss {stopper.best:.4f}")
    return summary


def export_onnx(model, path: Path, batches=(1, 3)) -> float:
    """Export (inputs ``image`` N x 3 x S x S; outputs ``albedo``, ``shading``, ``sun``) with a dynamic batch
    axis; returns the largest |torch - ONNX Runtime| over random batches of the sizes in ``batches``."""
    import onnxruntime as ort
    import torch

    model.eval()
    size = model.cfg.input_size
    torch.onnx.export(model, torch.rand(1, 3, size, size), str(path), input_names=["image"],
                      output_names=["albedo", "shading", "sun"],
                      dynamic_axes={k: {0: "batch"} for k in ("image", "albedo", "shading", "sun")},
                      opset_version=17, dynamo=False)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    g = torch.Generator().manual_seed(0)
    worst = 0.0
    for n in batches:
        x = torch.rand(n, 3, size, size, generator=g)
        with torch.no_grad():
            ref = [t.numpy() for t in model(x)]
        got = sess.run(None, {"image": x.numpy()})
        worst = max(worst, max(float(np.abs(a - b).max()) for a, b in zip(ref, got)))
    return worst


def load_model(checkpoint: str | Path):
    from .models import build

    ck = load_checkpoint(Path(checkpoint))
    model = build(ck["model_config"], ck["train_config"].get("input_size", 0))
    model.load_state_dict(ck["model"])
    model.eval()
    return model, ck
