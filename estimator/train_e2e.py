"""``sunlit train e2e``: trains the end-to-end spatio-temporal Transformer (Sec. 4.2.2) on sequences cut from
datagen panoramas (one field of view, random yaws, pitch within +-10 deg, one camera pipeline per sequence)
and on datagen sequences, with L_light = L_sun + L_param (Eq. 4.4 to 4.11).

L_sun is taken on the aligned mean of the token estimates (the model's output), L_param on the mean of the
normalised sky parameters; ``loss: sun`` drops L_param, as the thesis does for KITTI, and samples without
Lalonde-Matthews parameters never contribute to it. Batches depend only on (seed, epoch, step), so a resumed
run continues as if never killed. Ablation switches: ``loss``, ``posenc`` (cyclic | sinusoidal | none),
``frames`` and ``crops_per_frame``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from datagen.config import PipelineConfig
from . import config as _cfg
from .e2e import MAX_FRAMES, PARAM_GROUPS, ParamCodec, lm_vector, tokens_for_frames
from .errors import InputError
from .posenc import ENCODINGS
from .training import (BatchProducer, CsvLog, EarlyStopping, close_epoch, load_checkpoint, resume_run,
                       save_checkpoint, split_by_index, start_run)


@dataclass(frozen=True)
class TrainE2EConfig:
    model: str = "compact"
    frames: int = 8  # k frames per training sequence
    crops_per_frame: int = 4  # n crops per frame (k x n tokens)
    batch_size: int = 8  # sequences per step
    lr: float = 5e-4  # Transformer and heads
    backbone_lr: float = 1e-4
    weight_decay: float = 1e-4
    epochs: int = 30
    steps_per_epoch: int = 50
    patience: int = 6
    max_minutes: float = 0.0
    seed: int = 0
    threads: int = 0
    work_width: int = 160
    aspect: tuple[float, ...] = (1.333, 1.5, 1.778)
    crop_frac: tuple[float, float] = (0.35, 0.7)
    hfov_deg: tuple[float, float] = (50.0, 80.0)
    pitch_deg: tuple[float, float] = (-10.0, 10.0)
    yaw_span_deg: tuple[float, ...] = ()  # (lo, hi): panorama sequences pan over an arc of lo..hi deg; (): any yaws
    posenc: str = "cyclic"
    alpha: float = 1.0
    loss: str = "light"  # light: L_sun + L_param | sun: L_sun only
    token_loss: float = 0.0  # weight of L_sun on every token's own aligned estimate (0: on the mean only)
    init_backbone: str = ""  # a `sunlit train single` run's best.pt with the same trunk
    freeze_backbone_epochs: int = 0
    val_every: int = 10  # every val_every-th panorama / sequence (by index) is held back
    val_sequences: int = 3  # sequences cut from each held-back panorama
    pipeline: PipelineConfig = field(default_factory=PipelineConfig)


PRESETS = {
    "compact": {},
    # The paper's configuration: ResNet18 tokens, 8 frames x 4 crops, Adam at 1e-4.
    "paper": {"model": "paper", "lr": 1e-4, "backbone_lr": 1e-4, "epochs": 40, "steps_per_epoch": 500,
              "batch_size": 16, "work_width": 480},
    "tiny": {"model": "tiny", "frames": 2, "crops_per_frame": 2, "batch_size": 2, "epochs": 2, "steps_per_epoch": 2,
             "val_sequences": 1, "work_width": 64},
}


def load_train_config(path=None, preset=None) -> TrainE2EConfig:
    if preset and preset not in PRESETS:
        raise InputError(f"--preset: unknown preset {preset!r} (choose from {', '.join(PRESETS)})")
    cfg = _cfg.load(TrainE2EConfig, path, PRESETS.get(preset or "compact", {}))
    if cfg.posenc not in ENCODINGS:
        raise InputError(f"config: posenc must be one of {', '.join(ENCODINGS)}, got {cfg.posenc!r}")
    if cfg.loss not in ("light", "sun"):
        raise InputError(f"config: loss must be light or sun, got {cfg.loss!r}")
    if cfg.yaw_span_deg and (len(cfg.yaw_span_deg) != 2 or not 0 <= cfg.yaw_span_deg[0] <= cfg.yaw_span_deg[1]):
        raise InputError("config: yaw_span_deg must be [lo, hi] with 0 <= lo <= hi, or [] for any yaws")
    if not 1 <= cfg.frames <= MAX_FRAMES or cfg.crops_per_frame < 1:
        raise InputError(f"config: need 1 <= frames <= {MAX_FRAMES} and crops_per_frame >= 1")
    return cfg


# ------------------------------------------------------------------------------------------ data


@dataclass
class SeqSource:
    kind: str  # panorama | sequence
    path: Path
    sun_world: np.ndarray
    params: np.ndarray | None  # the 9 sky parameters, None without a Lalonde-Matthews block
    frames: list = field(default_factory=list)  # sequence: train_single.Source per frame
    pixels: np.ndarray | None = None  # panorama: float16 linear


def _lm(sky: dict | None):
    lm = (sky or {}).get("lalonde_matthews")
    return lm_vector(lm) if lm else None


def discover(data_dirs) -> list[tuple[int, SeqSource]]:
    from .train_single import discover as discover_frames

    out, seqs = [], {}
    for idx, src in discover_frames(data_dirs):
        if src.kind == "panorama":
            out.append((idx, SeqSource("panorama", src.path, src.sun_world, _lm(src.sky))))
        else:
            folder = src.path.parent.parent
            if folder not in seqs:
                seqs[folder] = SeqSource("sequence", folder, src.sun_world, _lm(src.sky))
                out.append((idx, seqs[folder]))
            seqs[folder].frames.append(src)
    return out


def load_pixels(src: SeqSource) -> None:
    from .exr import read_exr
    from .train_single import load_pixels as load_frame

    if src.kind == "panorama" and src.pixels is None:
        src.pixels = np.minimum(read_exr(src.path)[..., :3], 6e4).astype(np.float16)
    for f in src.frames:
        load_frame(f)


def make_sequence(src: SeqSource, cfg: TrainE2EConfig, rng: np.random.Generator, width: int, size: int):
    """One training sequence: crops (T,3,S,S), posenc (T,W), poses (T,3,3)."""
    from .crops import resize_to_width
    from .panoseq import cut_sequence

    if src.kind == "panorama":
        w = cfg.work_width
        h = int(round(w / float(rng.choice(cfg.aspect))))
        imgs, poses, hfov = cut_sequence(src.pixels.astype(np.float32), rng, cfg.frames, (w, h), cfg.hfov_deg,
                                         cfg.pitch_deg, pipeline=cfg.pipeline,
                                         yaw_span_deg=tuple(cfg.yaw_span_deg) or None)
        hfovs = [hfov] * cfg.frames
    else:
        pick = rng.choice(len(src.frames), cfg.frames, replace=len(src.frames) < cfg.frames)
        fr = [src.frames[int(i)] for i in pick]
        imgs = [resize_to_width(f.pixels, cfg.work_width) for f in fr]
        poses, hfovs = [f.R_world_from_camera for f in fr], [f.hfov_deg for f in fr]
    tok = tokens_for_frames(imgs, poses, hfovs, cfg.crops_per_frame, size, width, rng, cfg.posenc, cfg.alpha,
                            cfg.crop_frac, min_pixels=8)
    return tok.crops, tok.posenc, tok.R_world_from_camera.astype(np.float32)


def make_batch(sources: list[SeqSource], cfg: TrainE2EConfig, codec: ParamCodec, seed_seq, width: int, size: int):
    rng = np.random.default_rng(seed_seq)
    items = [sources[int(rng.integers(len(sources)))] for _ in range(cfg.batch_size)]
    return collate([(make_sequence(s, cfg, rng, width, size), s) for s in items], codec)


def collate(items, codec: ParamCodec):
    x = np.stack([it[0][0] for it in items])
    pe = np.stack([it[0][1] for it in items])
    R = np.stack([it[0][2] for it in items])
    sun = np.stack([it[1].sun_world for it in items]).astype(np.float32)
    has = np.array([it[1].params is not None for it in items])
    p = np.stack([codec.encode(it[1].params) if it[1].params is not None else np.zeros(9) for it in items])
    return x, pe, R, sun, p.astype(np.float32), has


def validation_set(val: list[SeqSource], cfg: TrainE2EConfig, codec: ParamCodec, width: int, size: int):
    rng = np.random.default_rng([cfg.seed, 999])
    items = []
    for s in val:
        for _ in range(cfg.val_sequences if s.kind == "panorama" else 1):
            items.append((make_sequence(s, cfg, rng, width, size), s))
    return collate(items, codec)


# ------------------------------------------------------------------------------------------ losses


def light_losses(sun_mean, params_mean, sun_true, params_true, has_params, use_param: bool, sun_tokens=None,
                 token_weight: float = 0.0) -> dict:
    """Eq. 4.11: L_light = L_sun (Eq. 4.4, on the aligned mean, world up = +Z) + L_param (Eq. 4.10), plus
    ``token_weight`` x L_sun on every token's aligned estimate (B, T, 3) when given."""
    import torch

    from .losses import sun_losses

    up = torch.tensor([0.0, 0.0, 1.0]).expand_as(sun_true)
    terms = sun_losses(sun_mean, sun_true, up)
    terms = {"sun": terms["total"], "cosine": terms["cosine"], "norm": terms["norm"], "hemi": terms["hemi"]}
    if sun_tokens is not None and token_weight > 0:
        b, t = sun_tokens.shape[:2]
        tok = sun_losses(sun_tokens.reshape(b * t, 3), sun_true.repeat_interleave(t, dim=0),
                         up.repeat_interleave(t, dim=0))
        terms["token"] = tok["total"]
    sq = (params_mean - params_true) ** 2
    groups = [sq[:, g].mean(dim=1) for g in PARAM_GROUPS.values()]  # Eq. 4.5 to 4.9
    l_param_each = torch.stack(groups, dim=1).mean(dim=1)  # Eq. 4.10
    mask = has_params.float()
    terms["param"] = (l_param_each * mask).sum() / mask.sum().clamp_min(1.0)
    terms["total"] = terms["sun"] + (terms["param"] if use_param else 0.0)
    if "token" in terms:
        terms["total"] = terms["total"] + token_weight * terms["token"]
    return terms


# ------------------------------------------------------------------------------------------ training


def export_onnx(model, path: Path, size: int, width: int, frames_checked=(1, 8, 16), crops: int = 4) -> float:
    """Export with dynamic batch and token axes; returns the largest |torch - ONNX Runtime| over
    ``frames_checked`` frames of ``crops`` crops."""
    import onnxruntime as ort
    import torch

    model.eval()
    dummy = (torch.rand(1, 8, 3, size, size), torch.rand(1, 8, width))
    torch.onnx.export(model, dummy, str(path), input_names=["crops", "posenc"], output_names=["tokens"],
                      dynamic_axes={"crops": {0: "batch", 1: "tokens"}, "posenc": {0: "batch", 1: "tokens"},
                                    "tokens": {0: "batch", 1: "tokens"}}, opset_version=17, dynamo=False)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    worst = 0.0
    g = torch.Generator().manual_seed(0)
    for k in frames_checked:
        x, pe = torch.rand(1, k * crops, 3, size, size, generator=g), torch.rand(1, k * crops, width, generator=g)
        with torch.no_grad():
            a = model(x, pe).numpy()
        b = sess.run(None, {"crops": x.numpy(), "posenc": pe.numpy()})[0]
        worst = max(worst, float(np.abs(a - b).max()))
    return worst


def train(cfg: TrainE2EConfig, data_dirs, run_dir: str | Path, resume: bool = False, progress: bool = True,
          log=print) -> dict:
    import torch
    from tqdm import tqdm

    from .losses import angular_error_deg_t
    from .models import build_e2e
    from .models.e2e import align_mean as align_mean_torch

    run_dir = start_run(run_dir, resume, "train_e2e", cfg, data_dirs, cfg.threads, cfg.seed)
    train_src, val_src = split_by_index(discover(data_dirs), cfg.val_every)
    with_params = [s.params for s in train_src if s.params is not None]
    if cfg.loss == "light" and not with_params:
        raise InputError("--data: no sample records Lalonde-Matthews parameters; use `loss: sun` in the config")
    codec = ParamCodec.fit(np.stack(with_params)) if with_params else ParamCodec((0.0,) * 9, (1.0,) * 9)
    for s in tqdm(train_src + val_src, desc="load data", unit="src", disable=not progress, leave=False):
        load_pixels(s)
    model = build_e2e(cfg.model)
    size, width = model.cfg.input_size, model.cfg.width
    if cfg.init_backbone and not resume:
        n = model.load_backbone(load_checkpoint(Path(cfg.init_backbone))["model"])
        log(f"backbone: {n} tensors from {cfg.init_backbone}")
    bb = list(model.backbone.net.parameters())
    bb_ids = {id(p) for p in bb}
    rest = [p for p in model.parameters() if id(p) not in bb_ids]
    opt = torch.optim.AdamW([{"params": bb, "lr": cfg.backbone_lr}, {"params": rest, "lr": cfg.lr}],
                            weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=[cfg.backbone_lr, cfg.lr],
                                                total_steps=cfg.epochs * cfg.steps_per_epoch, pct_start=0.1)
    card = {"kind": "e2e", "name": f"e2e-{cfg.model}", "model_config": cfg.model, "input_size": size,
            "width": width, "frames": cfg.frames, "crops_per_frame": cfg.crops_per_frame, "posenc": cfg.posenc,
            "alpha": cfg.alpha, "loss": cfg.loss, "token_loss": cfg.token_loss,
            "yaw_span_deg": list(cfg.yaw_span_deg), "work_width": cfg.work_width, "param_stats": codec.as_dict(),
            "data": [str(d) for d in data_dirs], "train_sources": len(train_src), "val_sources": len(val_src)}
    state = {"epoch": 0, "train_seconds": 0.0, "sequences_seen": 0}
    stopper = EarlyStopping(cfg.patience)
    if resume:
        ck = resume_run(run_dir, model, opt, stopper, sched)
        state, card = ck["state"], ck["card"]
        codec = ParamCodec.from_dict(card["param_stats"])
        log(f"resumed {run_dir} at epoch {state['epoch']}")
    val = [torch.from_numpy(a) for a in validation_set(val_src, cfg, codec, width, size)]
    logger = CsvLog(run_dir / "log.csv", ["epoch", "lr", "loss", "sun", "param", "train_median_deg",
                                          "val_median_deg", "val_mean_deg", "val_param_rmse", "sequences_per_s",
                                          "train_seconds"])

    def evaluate():
        model.eval()
        sun_p, par_p = [], []
        with torch.no_grad():
            for i in range(0, len(val[0]), 8):
                s, p, _ = align_mean_torch(model(val[0][i:i + 8], val[1][i:i + 8]), val[2][i:i + 8])
                sun_p.append(s)
                par_p.append(p)
        model.train()
        err = angular_error_deg_t(torch.cat(sun_p), val[3]).numpy()
        has = val[5].numpy()
        rmse = float(np.sqrt(np.mean((torch.cat(par_p).numpy()[has] - val[4].numpy()[has]) ** 2))) if has.any() else float("nan")
        return float(np.median(err)), float(np.mean(err)), rmse

    def save(path):
        save_checkpoint(path, {"model": model.state_dict(), "optimizer": opt.state_dict(),
                               "scheduler": sched.state_dict(), "state": state, "early_stopping": stopper.state(),
                               "model_config": cfg.model, "train_config": _cfg.to_dict(cfg), "card": card})

    stop_reason = "epochs done"
    try:
        while state["epoch"] < cfg.epochs:
            epoch = state["epoch"]
            frozen = epoch < cfg.freeze_backbone_epochs
            for p in bb:
                p.requires_grad_(not frozen)
            q = BatchProducer(lambda step, e=epoch: make_batch(train_src, cfg, codec, np.random.SeedSequence(
                [cfg.seed, e, step]), width, size), cfg.steps_per_epoch, 4)
            sums = {"total": 0.0, "sun": 0.0, "param": 0.0}
            errs = []
            t0 = time.perf_counter()
            bar = tqdm(range(cfg.steps_per_epoch), desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="step",
                       disable=not progress, leave=False, dynamic_ncols=True)
            for step in bar:
                x, pe, R, sun, par, has = (torch.from_numpy(a) for a in q.get())
                s_mean, p_mean, s_tok = align_mean_torch(model(x, pe), R)
                terms = light_losses(s_mean, p_mean, sun, par, has, cfg.loss == "light", s_tok, cfg.token_loss)
                opt.zero_grad(set_to_none=True)
                terms["total"].backward()
                opt.step()
                sched.step()
                for k in sums:
                    sums[k] += float(terms[k].detach())
                errs.append(angular_error_deg_t(s_mean.detach(), sun).numpy())
                bar.set_postfix(loss=f"{sums['total'] / (step + 1):.3f}", med=f"{np.median(np.concatenate(errs)):.1f}°")
            dt = time.perf_counter() - t0
            state["train_seconds"] += dt
            state["sequences_seen"] += cfg.steps_per_epoch * cfg.batch_size
            vmed, vmean, vrmse = evaluate()
            state["epoch"] = epoch + 1
            n = cfg.steps_per_epoch
            train_med = float(np.median(np.concatenate(errs)))
            sps = n * cfg.batch_size / dt
            logger.row(epoch=epoch + 1, lr=float(sched.get_last_lr()[-1]), loss=sums["total"] / n, sun=sums["sun"] / n,
                       param=sums["param"] / n, train_median_deg=train_med, val_median_deg=vmed, val_mean_deg=vmean,
                       val_param_rmse=vrmse, sequences_per_s=sps, train_seconds=state["train_seconds"])
            reason = close_epoch(stopper, vmed, save, run_dir, state["train_seconds"], cfg.max_minutes)
            log(f"epoch {epoch + 1}{' (backbone frozen)' if frozen else ''}: loss {sums['total'] / n:.3f}, train "
                f"median {train_med:.1f} deg, val median {vmed:.1f} deg (best {stopper.best:.1f}), val parameter "
                f"RMSE {vrmse:.2f}, {sps:.2f} sequences/s")
            if reason:
                stop_reason = reason
                break
    finally:
        logger.close()
    ck = load_checkpoint(run_dir / "best.pt")
    model.load_state_dict(ck["model"])
    diff = export_onnx(model, run_dir / "model.onnx", size, width, crops=cfg.crops_per_frame)
    card.update({"val_median_deg": stopper.best, "epochs": state["epoch"], "train_seconds": state["train_seconds"],
                 "sequences_seen": state["sequences_seen"], "stop": stop_reason, "onnx_max_abs_diff": diff})
    (run_dir / "model.json").write_text(json.dumps(card, indent=2))
    log(f"{stop_reason}; best validation median {stopper.best:.2f} deg; exported {run_dir / 'model.onnx'} "
        f"(ONNX Runtime vs torch max |diff| {diff:.1e} for 1, 8 and 16 frames)")
    return card
