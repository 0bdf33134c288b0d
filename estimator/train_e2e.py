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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import config as _cfg
from .core.camera_pipeline import PipelineConfig
from .core.defaults import WORK_WIDTH
from .core.e2e import MAX_FRAMES, PARAM_GROUPS, ParamCodec, lm_vector, tokens_for_frames
from .core.errors import InputError
from .core.posenc import ENCODINGS
from .training import TrainTask, fit, split_by_index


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
    device: str = "auto"  # auto (a CUDA GPU when torch sees one), cpu or cuda
    workers: int = 0  # batch-making threads (0: 1 on up to 4 cores, else half the cores, at most 8)
    work_width: int = WORK_WIDTH
    aspect: tuple[float, ...] = (1.333, 1.5, 1.778)
    crop_frac: tuple[float, float] = (0.35, 0.7)
    hfov_deg: tuple[float, float] = (50.0, 80.0)
    pitch_deg: tuple[float, float] = (-10.0, 10.0)
    yaw_span_deg: tuple[float, ...] = ()  # (lo, hi): panorama sequences pan over an arc of lo..hi deg; (): any yaws
    static_share: float = 0.0  # share of panorama sequences cut as a locked-off plate (one view, repeated)
    posenc: str = "cyclic"
    alpha: float = 1.0
    loss: str = "light"  # light: L_sun + L_param | sun: L_sun only
    token_loss: float = 0.0  # weight of L_sun on every token's own aligned estimate (0: on the mean only)
    sun_loss: str = "eq4.4"  # L_sun: eq4.4 (the thesis) or decoupled (elevation and azimuth terms, estimator/losses.py)
    init_backbone: str = ""  # a `sunlit train single` run's best.pt with the same trunk
    init_from: str = ""  # fine-tune: start the whole model from an end-to-end network (best.pt, or .onnx + card)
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
    from .losses import LOSSES

    if preset and preset not in PRESETS:
        raise InputError(f"--preset: unknown preset {preset!r} (choose from {', '.join(PRESETS)})")
    cfg = _cfg.load(TrainE2EConfig, path, PRESETS.get(preset or "compact", {}))
    if cfg.posenc not in ENCODINGS:
        raise InputError(f"config: posenc must be one of {', '.join(ENCODINGS)}, got {cfg.posenc!r}")
    if cfg.loss not in ("light", "sun"):
        raise InputError(f"config: loss must be light or sun, got {cfg.loss!r}")
    if cfg.sun_loss not in LOSSES:
        raise InputError(f"config: sun_loss must be one of {', '.join(LOSSES)}, not {cfg.sun_loss!r}")
    if cfg.yaw_span_deg and (len(cfg.yaw_span_deg) != 2 or not 0 <= cfg.yaw_span_deg[0] <= cfg.yaw_span_deg[1]):
        raise InputError("config: yaw_span_deg must be [lo, hi] with 0 <= lo <= hi, or [] for any yaws")
    if not 0.0 <= cfg.static_share <= 1.0:
        raise InputError(f"config: static_share must lie in [0, 1], got {cfg.static_share}")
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
    from .core.crops import resize_to_width
    from .panoseq import cut_path, cut_sequence

    if src.kind == "panorama":
        w = cfg.work_width
        h = int(round(w / float(rng.choice(cfg.aspect))))
        if cfg.static_share and rng.random() < cfg.static_share:  # a locked-off plate, as users film them
            imgs, poses, hfov, _ = cut_path(src.pixels.astype(np.float32), rng, "static", cfg.frames, (w, h),
                                            src.sun_world, None, cfg.hfov_deg, cfg.pipeline, cfg.pitch_deg)
        else:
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
                 token_weight: float = 0.0, sun_loss: str = "eq4.4") -> dict:
    """Eq. 4.11: L_light = L_sun (Eq. 4.4, or the ``decoupled`` loss, on the aligned mean, world up = +Z) +
    L_param (Eq. 4.10), plus ``token_weight`` x L_sun on every token's aligned estimate (B, T, 3) when given."""
    import torch

    from .losses import sun_losses

    up = torch.tensor([0.0, 0.0, 1.0], device=sun_true.device).expand_as(sun_true)
    terms = sun_losses(sun_mean, sun_true, up, sun_loss)
    terms = {"sun": terms["total"], "cosine": terms["cosine"], "norm": terms["norm"], "hemi": terms["hemi"]}
    if sun_tokens is not None and token_weight > 0:
        b, t = sun_tokens.shape[:2]
        tok = sun_losses(sun_tokens.reshape(b * t, 3), sun_true.repeat_interleave(t, dim=0),
                         up.repeat_interleave(t, dim=0), sun_loss)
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


class E2ETask(TrainTask):
    """The end-to-end model (Sec. 4.4): L_light on sequences of crop tokens, validated by the median angular
    error of the aligned mean on the held-back sources."""

    section = "train_e2e"
    unit = "sequence"

    def setup(self, resume, log):
        import torch
        from tqdm import tqdm

        from .models import build_e2e
        from .training import load_checkpoint

        cfg = self.cfg
        self.train_src, self.val_src = split_by_index(discover(self.data_dirs), cfg.val_every)
        with_params = [s.params for s in self.train_src if s.params is not None]
        if cfg.loss == "light" and not with_params:
            raise InputError("--data: no sample records Lalonde-Matthews parameters; use `loss: sun` in the config")
        self.codec = ParamCodec.fit(np.stack(with_params)) if with_params else ParamCodec((0.0,) * 9, (1.0,) * 9)
        for s in tqdm(self.train_src + self.val_src, desc="load data", unit="src", disable=not self.progress, leave=False):
            load_pixels(s)
        self.model = model = build_e2e(cfg.model)
        self.size, self.width = model.cfg.input_size, model.cfg.width
        if cfg.init_backbone and cfg.init_from:
            raise InputError("config: init_backbone and init_from both start the trunk; give one")
        if cfg.init_backbone and not resume:
            n = model.load_backbone(load_checkpoint(Path(cfg.init_backbone))["model"])
            log(f"backbone: {n} tensors from {cfg.init_backbone}")
        if cfg.init_from and not resume:
            self._init_from(cfg, log)
        self.bb = list(model.backbone.net.parameters())
        bb_ids = {id(p) for p in self.bb}
        rest = [p for p in model.parameters() if id(p) not in bb_ids]
        self.optimizer = torch.optim.AdamW([{"params": self.bb, "lr": cfg.backbone_lr}, {"params": rest, "lr": cfg.lr}],
                                           weight_decay=cfg.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.OneCycleLR(self.optimizer, max_lr=[cfg.backbone_lr, cfg.lr],
                                                             total_steps=cfg.epochs * cfg.steps_per_epoch, pct_start=0.1)
        self.card = {"kind": "e2e", "name": f"e2e-{cfg.model}", "model_config": cfg.model, "input_size": self.size,
                     "width": self.width, "frames": cfg.frames, "crops_per_frame": cfg.crops_per_frame,
                     "posenc": cfg.posenc, "alpha": cfg.alpha, "loss": cfg.loss, "token_loss": cfg.token_loss,
                     "sun_loss": cfg.sun_loss,
                     "yaw_span_deg": list(cfg.yaw_span_deg), "work_width": cfg.work_width,
                     "param_stats": self.codec.as_dict(), "data": [str(d) for d in self.data_dirs],
                     "train_sources": len(self.train_src), "val_sources": len(self.val_src)}
        if self.init_record:
            self.card["init_from"] = self.init_record
        self._val = None

    def _init_from(self, cfg, log):
        """Fine-tuning: the whole model from ``init_from``, whose parameter normalisation the heads keep."""
        import torch

        from .checkpoints import init_weights

        batches = [tuple(torch.from_numpy(a) for a in make_batch(
            self.train_src, cfg, self.codec, np.random.SeedSequence([cfg.seed, 10**6, i]), self.width, self.size)[:2])
            for i in range(4)]
        got = init_weights(self.model, cfg.init_from, f"e2e-{cfg.model}", tuple(b[:1] for b in batches[0]), batches)
        card = got["card"]
        for key in ("posenc", "alpha"):
            if key in card and card[key] != getattr(cfg, key):
                raise InputError(f"init_from: {cfg.init_from} was trained with {key} {card[key]!r}, the config "
                                 f"says {getattr(cfg, key)!r}")
        if card.get("param_stats"):
            self.codec = ParamCodec.from_dict(card["param_stats"])
        self.init_record = got["init_from"]
        log(f"init_from: {cfg.init_from}")

    def restore(self, checkpoint):
        self.card = checkpoint["card"]
        self.init_record = self.card.get("init_from")
        self.codec = ParamCodec.from_dict(self.card["param_stats"])

    def checkpoint_extra(self):
        return {"card": self.card}

    @property
    def val(self):
        import torch

        if self._val is None:  # after a resume's restore: the validation targets use the run's codec
            self._val = [torch.from_numpy(a) for a in validation_set(self.val_src, self.cfg, self.codec, self.width,
                                                                      self.size)]
        return self._val

    def steps(self, epoch):
        return self.cfg.steps_per_epoch

    def begin_epoch(self, epoch):
        frozen = epoch < self.cfg.freeze_backbone_epochs
        for p in self.bb:
            p.requires_grad_(not frozen)
        return " (backbone frozen)" if frozen else ""

    def make_batch(self, epoch, step):
        return make_batch(self.train_src, self.cfg, self.codec, np.random.SeedSequence([self.cfg.seed, epoch, step]),
                          self.width, self.size)

    def train_step(self, batch):
        from .losses import angular_error_deg_t
        from .models.e2e import align_mean as align_mean_torch

        x, pe, R, sun, par, has = self.to_device(*batch)
        with self.autocast():
            tokens = self.model(x, pe)
        s_mean, p_mean, s_tok = align_mean_torch(tokens.float(), R)
        terms = light_losses(s_mean, p_mean, sun, par, has, self.cfg.loss == "light", s_tok, self.cfg.token_loss,
                             self.cfg.sun_loss)
        self.optimizer.zero_grad(set_to_none=True)
        terms["total"].backward()
        self.optimizer.step()
        self.scheduler.step()
        out = {k: float(terms[k].detach()) for k in ("total", "sun", "param")}
        out["errors"] = angular_error_deg_t(s_mean.detach(), sun).cpu().numpy()
        return out

    def validate(self):
        import torch

        from .losses import angular_error_deg_t
        from .models.e2e import align_mean as align_mean_torch

        val = self.val
        self.model.eval()
        sun_p, par_p = [], []
        with torch.no_grad():
            for i in range(0, len(val[0]), 8):
                with self.autocast():
                    tokens = self.model(val[0][i:i + 8].to(self.device), val[1][i:i + 8].to(self.device))
                s, p, _ = align_mean_torch(tokens.float().cpu(), val[2][i:i + 8])
                sun_p.append(s)
                par_p.append(p)
        self.model.train()
        err = angular_error_deg_t(torch.cat(sun_p), val[3]).numpy()
        has = val[5].numpy()
        rmse = float(np.sqrt(np.mean((torch.cat(par_p).numpy()[has] - val[4].numpy()[has]) ** 2))) if has.any() else float("nan")
        out = {"score": float(np.median(err)), "val_median_deg": float(np.median(err)),
               "val_mean_deg": float(np.mean(err)), "val_param_rmse": rmse}
        if self.cfg.sun_loss == "decoupled":  # early stopping on the sun loss trained (train_single says why)
            from .losses import sun_losses

            up = torch.tensor([0.0, 0.0, 1.0]).expand_as(val[3])
            out["val_loss"] = out["score"] = float(sun_losses(torch.cat(sun_p), val[3].float(), up, "decoupled")["total"])
        return out

    @property
    def columns(self):
        extra = ["val_loss"] if self.cfg.sun_loss == "decoupled" else []
        return ["sun", "param", *extra, "val_median_deg", "val_mean_deg", "val_param_rmse"]

    def describe(self, epoch, row, best, note):
        score = f"val sun loss {row['val_loss']:.4f}, " if self.cfg.sun_loss == "decoupled" else ""
        return (f"epoch {epoch}{note}: loss {row['loss']:.3f}, train median {row['train_median_deg']:.1f} deg, {score}val "
                f"median {row['val_median_deg']:.1f} deg (best {best:.4g}), val parameter RMSE {row['val_param_rmse']:.2f}")

    def finish(self, run_dir, summary):
        cfg = self.cfg
        diff = export_onnx(self.model, run_dir / "model.onnx", self.size, self.width, crops=cfg.crops_per_frame)
        decoupled = cfg.sun_loss == "decoupled"
        if self.card.get("init_from"):
            self.card["init_from"]["val_score" if decoupled else "val_median_deg"] = summary.get("initial_score")
        self.card.update({"val_median_deg": summary["best_metrics"].get("val_median_deg", summary["best"]),
                          "val_score": summary["best"], "epochs": summary["epochs"],
                          "train_seconds": summary["train_seconds"], "sequences_seen": summary["seen"],
                          "stop": summary["stop"], "device": summary["device"], "throughput": summary["throughput"],
                          "onnx_max_abs_diff": diff})
        (run_dir / "model.json").write_text(json.dumps(self.card, indent=2))
        self.log(f"{summary['stop']}; best validation median {self.card['val_median_deg']:.2f} deg; exported "
                 f"{run_dir / 'model.onnx'} (ONNX Runtime vs torch max |diff| {diff:.1e} for 1, 8 and 16 frames)")
        return self.card


def train(cfg: TrainE2EConfig, data_dirs, run_dir: str | Path, resume: bool = False, progress: bool = True,
          log=print) -> dict:
    """Train the end-to-end model; returns its card (run_dir/model.json)."""
    return fit(E2ETask(cfg, data_dirs, progress, log), cfg, data_dirs, run_dir, resume, progress, log)
