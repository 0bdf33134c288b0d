"""``sunlit train single``: trains the single-image network (Sec. 4.2.1) on crops cut from datagen panoramas
(SUN360 protocol, Sec. 4.3.1: random yaw, pitch within +-10 deg, FOV 50-80 deg) and datagen sequences.

Training frames go through the same camera pipeline as datagen previews and are cropped exactly as
``sunlit estimate`` crops footage, so the network sees at training what it will see at inference.
Batches depend only on (seed, epoch, step): a resumed run continues as if never killed.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from datagen.config import PipelineConfig
from . import config as _cfg
from .crops import cut_crops, perspective_from_equirect, sample_crops, sample_view
from .errors import InputError
from .exr import read_exr
from .training import (BatchProducer, CsvLog, EarlyStopping, close_epoch, load_checkpoint, resume_run,
                       save_checkpoint, split_by_index, start_run)


@dataclass(frozen=True)
class TrainSingleConfig:
    model: str = "compact"
    batch_size: int = 64
    crops_per_frame: int = 4
    lr: float = 1e-3
    weight_decay: float = 1e-4
    epochs: int = 40
    steps_per_epoch: int = 200
    patience: int = 6  # epochs without improvement of the validation median before stopping
    max_minutes: float = 0.0  # stop after this much training time (0: no limit)
    seed: int = 0
    threads: int = 0  # torch threads (0: all cores)
    work_width: int = 160  # frames are cut (and footage downscaled) to this width before cropping
    crop_frac: tuple[float, float] = (0.35, 0.7)
    hfov_deg: tuple[float, float] = (50.0, 80.0)
    pitch_deg: tuple[float, float] = (-10.0, 10.0)
    aspect: tuple[float, ...] = (1.333, 1.5, 1.778)
    flip: bool = True
    val_every: int = 10  # every val_every-th panorama / sequence (by index) is held back for validation
    val_frames: int = 8
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)


PRESETS = {
    "compact": {},
    # The paper's recipe (Sec. 4.3.1): 256x256 input, Adam at 1e-4, batch 64, about 18 epochs with early stopping.
    "paper": {"model": "paper", "lr": 1e-4, "batch_size": 64, "epochs": 18, "steps_per_epoch": 2000,
              "work_width": 640, "crops_per_frame": 8},
    "tiny": {"model": "tiny", "batch_size": 16, "epochs": 2, "steps_per_epoch": 3, "val_frames": 2, "work_width": 64},
}


def load_train_config(path=None, preset=None) -> TrainSingleConfig:
    if preset and preset not in PRESETS:
        raise InputError(f"--preset: unknown preset {preset!r} (choose from {', '.join(PRESETS)})")
    cfg = _cfg.load(TrainSingleConfig, path, PRESETS.get(preset or "compact", {}))
    if cfg.batch_size % cfg.crops_per_frame:
        raise InputError("config: batch_size must be a multiple of crops_per_frame")
    return cfg


# ------------------------------------------------------------------------------------------ data


@dataclass
class Source:
    kind: str  # panorama | frame
    path: Path
    sun_world: np.ndarray
    R_world_from_camera: np.ndarray | None = None
    hfov_deg: float | None = None
    pixels: np.ndarray | None = None  # panorama: float16 linear; frame: uint8 sRGB
    sky: dict | None = None  # meta.json's sky block (the e2e trainer reads its Lalonde-Matthews parameters)


def discover(data_dirs) -> list[tuple[int, Source]]:
    """(sample index, source) for every panorama and sequence frame of the datasets; the caller splits
    train and validation by index, so all frames of a sequence fall on one side."""
    out = []
    for d in data_dirs:
        d = Path(d)
        if not (d / "dataset.yaml").is_file():
            raise InputError(f"--data: {d} is not a sunlit dataset (no dataset.yaml)")
        for s in sorted(d.iterdir()):
            if s.name.startswith("pano_") and (s / "meta.json").is_file():
                m = json.loads((s / "meta.json").read_text())
                out.append((int(m["index"]), Source("panorama", s / "image.exr", np.asarray(m["sun_world"]),
                                                           sky=m.get("sky"))))
            elif s.name.startswith("seq_") and (s / "poses.json").is_file():
                p = json.loads((s / "poses.json").read_text())
                idx = int(s.name.split("_")[1])
                for fr in p["frames"]:
                    m = json.loads(((s / fr["image"]).parent / "meta.json").read_text())
                    out.append((idx, Source("frame", s / fr["image"], np.asarray(m["sun_world"]),
                                            np.asarray(m["R_world_from_camera"]), float(m["hfov_deg"]),
                                            sky=m.get("sky"))))
    if not out:
        raise InputError(f"--data: no panoramas or sequences found in {', '.join(map(str, data_dirs))}")
    return out


def load_pixels(src: Source) -> None:
    from PIL import Image

    if src.pixels is None:
        if src.kind == "panorama":
            src.pixels = np.minimum(read_exr(src.path)[..., :3], 6e4).astype(np.float16)
        else:
            src.pixels = np.asarray(Image.open(src.path).convert("RGB"))


def make_frame(src: Source, cfg: TrainSingleConfig, rng: np.random.Generator):
    """A training frame (uint8 sRGB), its hfov and R_world_from_camera."""
    from datagen.camera_pipeline import apply, sample_params
    from .crops import resize_to_width

    if src.kind == "panorama":
        R, hfov = sample_view(rng, cfg.hfov_deg, cfg.pitch_deg)
        w = cfg.work_width
        h = int(round(w / float(rng.choice(cfg.aspect))))
        lin = perspective_from_equirect(src.pixels.astype(np.float32), R, hfov, w, h)
        return apply(lin, sample_params(cfg.pipeline, rng)), hfov, R
    return resize_to_width(src.pixels, cfg.work_width), src.hfov_deg, src.R_world_from_camera


def crops_with_labels(src: Source, cfg: TrainSingleConfig, rng: np.random.Generator, n: int, size: int):
    frame, hfov, R = make_frame(src, cfg, rng)
    crops = sample_crops(frame.shape[:2], hfov, n, rng, cfg.crop_frac, min_pixels=8)
    x = cut_crops(frame, crops, size)
    R_wc = np.stack([R @ c.R_camera_from_crop for c in crops])  # world from crop
    y = np.einsum("nji,j->ni", R_wc, src.sun_world)  # sun in each crop frame
    up = R_wc[:, 2, :]  # world +Z in each crop frame (row 2 of R = R^T e_z)
    if cfg.flip:
        flip = rng.random(n) < 0.5
        x[flip] = x[flip][..., ::-1]
        y[flip, 0] *= -1
        up[flip, 0] *= -1
    return x, y, up


def make_batch(train: list[Source], cfg: TrainSingleConfig, seed_seq, size: int):
    rng = np.random.default_rng(seed_seq)
    k = cfg.crops_per_frame
    xs, ys, ups = [], [], []
    for _ in range(cfg.batch_size // k):
        src = train[int(rng.integers(len(train)))]
        x, y, up = crops_with_labels(src, cfg, rng, k, size)
        xs.append(x)
        ys.append(y)
        ups.append(up)
    return np.concatenate(xs), np.concatenate(ys).astype(np.float32), np.concatenate(ups).astype(np.float32)


def validation_set(val: list[Source], cfg: TrainSingleConfig, size: int):
    rng = np.random.default_rng([cfg.seed, 999])
    xs, ys = [], []
    for src in val:
        for _ in range(cfg.val_frames if src.kind == "panorama" else 1):
            x, y, _ = crops_with_labels(src, replace(cfg, flip=False), rng, cfg.crops_per_frame, size)
            xs.append(x)
            ys.append(y)
    return np.concatenate(xs), np.concatenate(ys)


# ------------------------------------------------------------------------------------------ training


def train(cfg: TrainSingleConfig, data_dirs, run_dir: str | Path, resume: bool = False, progress: bool = True,
          log=print) -> dict:
    import torch
    from tqdm import tqdm

    from .inference import export_onnx
    from .losses import angular_error_deg_t, sun_losses
    from .models import build_sunnet

    run_dir = start_run(run_dir, resume, "train_single", cfg, data_dirs, cfg.threads, cfg.seed)
    train_src, val_src = split_by_index(discover(data_dirs), cfg.val_every)
    for s in tqdm(train_src + val_src, desc="load data", unit="src", disable=not progress, leave=False):
        load_pixels(s)
    model = build_sunnet(cfg.model)
    size = model.cfg.input_size
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    total_steps = cfg.epochs * cfg.steps_per_epoch
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=total_steps, pct_start=0.1)
    state = {"epoch": 0, "train_seconds": 0.0, "crops_seen": 0}
    stopper = EarlyStopping(cfg.patience)
    if resume:
        state = resume_run(run_dir, model, opt, stopper, sched)["state"]
        log(f"resumed {run_dir} at epoch {state['epoch']}")
    xv, yv = validation_set(val_src, cfg, size)
    logger = CsvLog(run_dir / "log.csv", ["epoch", "lr", "loss", "cosine", "norm", "hemi", "train_median_deg",
                                          "val_median_deg", "val_mean_deg", "crops_per_s", "train_seconds"])

    def evaluate():
        model.eval()
        preds = []
        with torch.no_grad():
            for i in range(0, len(xv), 256):
                preds.append(model(torch.from_numpy(xv[i:i + 256])))
        model.train()
        err = angular_error_deg_t(torch.cat(preds), torch.from_numpy(yv).float()).numpy()
        return float(np.median(err)), float(np.mean(err))

    def save(path):
        save_checkpoint(path, {"model": model.state_dict(), "optimizer": opt.state_dict(),
                               "scheduler": sched.state_dict(), "state": state, "early_stopping": stopper.state(),
                               "model_config": cfg.model, "train_config": _cfg.to_dict(cfg)})

    stop_reason = "epochs done"
    try:
        while state["epoch"] < cfg.epochs:
            epoch = state["epoch"]
            q = BatchProducer(lambda step, e=epoch: make_batch(train_src, cfg, np.random.SeedSequence(
                [cfg.seed, e, step]), size), cfg.steps_per_epoch, 6)
            sums = {"total": 0.0, "cosine": 0.0, "norm": 0.0, "hemi": 0.0}
            errs = []
            t0 = time.perf_counter()
            bar = tqdm(range(cfg.steps_per_epoch), desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="step",
                       disable=not progress, leave=False, dynamic_ncols=True)
            for step in bar:
                x, y, up = q.get()
                xt, yt = torch.from_numpy(x), torch.from_numpy(y)
                pred = model(xt)
                terms = sun_losses(pred, yt, torch.from_numpy(up))
                opt.zero_grad(set_to_none=True)
                terms["total"].backward()
                opt.step()
                sched.step()
                for k in sums:
                    sums[k] += terms[k].item()
                errs.append(angular_error_deg_t(pred.detach(), yt).numpy())
                if step % 10 == 0:
                    bar.set_postfix(loss=f"{sums['total'] / (step + 1):.3f}",
                                    med=f"{np.median(np.concatenate(errs)):.1f}°")
            dt = time.perf_counter() - t0
            state["train_seconds"] += dt
            state["crops_seen"] += cfg.steps_per_epoch * cfg.batch_size
            vmed, vmean = evaluate()
            state["epoch"] = epoch + 1
            n = cfg.steps_per_epoch
            train_med = float(np.median(np.concatenate(errs)))
            logger.row(epoch=epoch + 1, lr=float(sched.get_last_lr()[0]), loss=sums["total"] / n,
                       cosine=sums["cosine"] / n, norm=sums["norm"] / n, hemi=sums["hemi"] / n,
                       train_median_deg=train_med, val_median_deg=vmed, val_mean_deg=vmean,
                       crops_per_s=n * cfg.batch_size / dt, train_seconds=state["train_seconds"])
            reason = close_epoch(stopper, vmed, save, run_dir, state["train_seconds"], cfg.max_minutes)
            log(f"epoch {epoch + 1}: loss {sums['total'] / n:.3f}, train median {train_med:.1f} deg, val median "
                f"{vmed:.1f} deg (best {stopper.best:.1f}), {n * cfg.batch_size / dt:.0f} crops/s")
            if reason:
                stop_reason = reason
                break
    finally:
        logger.close()
    ck = load_checkpoint(run_dir / "best.pt")
    model.load_state_dict(ck["model"])
    onnx_path = export_onnx(model, run_dir / "model.onnx", size)
    card = {"name": f"sunnet-{cfg.model}", "input_size": size, "work_width": cfg.work_width,
            "crops_per_frame_default": 32, "val_median_deg": stopper.best, "epochs": state["epoch"],
            "train_seconds": state["train_seconds"], "crops_seen": state["crops_seen"],
            "train_sources": len(train_src), "val_sources": len(val_src), "stop": stop_reason,
            "data": [str(d) for d in data_dirs]}
    (run_dir / "model.json").write_text(json.dumps(card, indent=2))
    log(f"{stop_reason}; best validation median {stopper.best:.2f} deg; exported {onnx_path}")
    return card
