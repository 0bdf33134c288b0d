"""``sunlit train single``: trains the single-image network (Sec. 4.2.1) on crops cut from datagen panoramas
(SUN360 protocol, Sec. 4.3.1: random yaw, pitch within +-10 deg, FOV 50-80 deg) and datagen sequences.

Training frames go through the same camera pipeline as datagen previews and are cropped exactly as
``sunlit estimate`` crops footage, so the network sees at training what it will see at inference.
Batches depend only on (seed, epoch, step): a resumed run continues as if never killed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from . import config as _cfg
from .core.camera_pipeline import PipelineConfig
from .core.crops import cut_crops, perspective_from_equirect, sample_crops, sample_view
from .core.defaults import CROPS_PER_FRAME, WORK_WIDTH
from .core.errors import InputError
from .exr import read_exr
from .training import TrainTask, fit, split_by_index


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
    device: str = "auto"  # auto (a CUDA GPU when torch sees one), cpu or cuda
    workers: int = 0  # batch-making threads (0: 1 on up to 4 cores, else half the cores, at most 8)
    work_width: int = WORK_WIDTH  # frames are cut (and footage downscaled) to this width before cropping
    crop_frac: tuple[float, float] = (0.35, 0.7)
    hfov_deg: tuple[float, float] = (50.0, 80.0)
    pitch_deg: tuple[float, float] = (-10.0, 10.0)
    aspect: tuple[float, ...] = (1.333, 1.5, 1.778)
    flip: bool = True
    sun_loss: str = "eq4.4"  # eq4.4 (the thesis) or decoupled (elevation and azimuth terms, estimator/losses.py)
    val_every: int = 10  # every val_every-th panorama / sequence (by index) is held back for validation
    val_frames: int = 8
    init_from: str = ""  # fine-tune: start from this four-stage network (a run's best.pt, or an .onnx with its card)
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
    from .losses import LOSSES

    if cfg.sun_loss not in LOSSES:
        raise InputError(f"config: sun_loss must be one of {', '.join(LOSSES)}, not {cfg.sun_loss!r}")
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
    from . import dataset

    out = []
    for d in data_dirs:
        d = dataset.require_dataset(d)
        for s in dataset.panoramas(d):
            m = dataset.read_meta(s)
            out.append((int(m["index"]), Source("panorama", s / "image.exr", np.asarray(m["sun_world"]),
                                                sky=m.get("sky"))))
        for s in dataset.sequences(d):
            for image, m in dataset.sequence_frames(s):
                out.append((dataset.sample_index(s), Source("frame", image, np.asarray(m["sun_world"]),
                                                             np.asarray(m["R_world_from_camera"]),
                                                             float(m["hfov_deg"]), sky=m.get("sky"))))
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
    from estimator.core.camera_pipeline import apply, sample_params

    from .core.crops import resize_to_width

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
    """Crops, sun vectors and up vectors (each crop's frame) of the held-back sources, fixed by the seed."""
    rng = np.random.default_rng([cfg.seed, 999])
    xs, ys, ups = [], [], []
    for src in val:
        for _ in range(cfg.val_frames if src.kind == "panorama" else 1):
            x, y, up = crops_with_labels(src, replace(cfg, flip=False), rng, cfg.crops_per_frame, size)
            xs.append(x)
            ys.append(y)
            ups.append(up)
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(ups)


# ------------------------------------------------------------------------------------------ training


class SingleTask(TrainTask):
    """The four-stage model's crop network (Sec. 4.3.1): Eq. 4.4's losses on crops cut from panoramas and
    rendered frames, validated by the median angular error on the held-back sources (with the decoupled loss,
    by that loss on them: the median angle rewards the hedged answers the loss is there to stop)."""

    section = "train_single"
    unit = "crop"
    queue_size = 6

    @property
    def columns(self):
        if self.cfg.sun_loss == "decoupled":  # early stopping on the loss trained, not on the angle it trades off
            return ["cosine", "elevation", "azimuth", "norm", "hemi", "val_loss", "val_median_deg", "val_mean_deg"]
        return ["cosine", "norm", "hemi", "val_median_deg", "val_mean_deg"]

    def setup(self, resume, log):
        import torch
        from tqdm import tqdm

        from .models import build_sunnet

        cfg = self.cfg
        self.train_src, self.val_src = split_by_index(discover(self.data_dirs), cfg.val_every)
        for s in tqdm(self.train_src + self.val_src, desc="load data", unit="src", disable=not self.progress, leave=False):
            load_pixels(s)
        self.model = build_sunnet(cfg.model)
        self.size = self.model.cfg.input_size
        if cfg.init_from and not resume:
            from .checkpoints import init_weights

            batches = [(torch.from_numpy(make_batch(self.train_src, cfg, np.random.SeedSequence([cfg.seed, 10**6, i]),
                                                    self.size)[0]),) for i in range(4)]
            self.init_record = init_weights(self.model, cfg.init_from, f"sunnet-{cfg.model}", (batches[0][0][:8],),
                                            batches)["init_from"]
            log(f"init_from: {cfg.init_from}")
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.OneCycleLR(self.optimizer, max_lr=cfg.lr,
                                                             total_steps=cfg.epochs * cfg.steps_per_epoch, pct_start=0.1)
        self.xv, self.yv, self.upv = validation_set(self.val_src, cfg, self.size)

    def checkpoint_extra(self):
        return {"init_from": self.init_record}

    def restore(self, checkpoint):
        self.init_record = checkpoint.get("init_from")

    def steps(self, epoch):
        return self.cfg.steps_per_epoch

    def make_batch(self, epoch, step):
        return make_batch(self.train_src, self.cfg, np.random.SeedSequence([self.cfg.seed, epoch, step]), self.size)

    def train_step(self, batch):
        from .losses import angular_error_deg_t, sun_losses

        x, y, up = self.to_device(*batch)
        with self.autocast():
            pred = self.model(x)
        terms = sun_losses(pred.float(), y, up, self.cfg.sun_loss)
        self.optimizer.zero_grad(set_to_none=True)
        terms["total"].backward()
        self.optimizer.step()
        self.scheduler.step()
        out = {k: v.item() for k, v in terms.items()}
        out["errors"] = angular_error_deg_t(pred.detach().float(), y).cpu().numpy()
        return out

    def validate(self):
        import torch

        from .losses import angular_error_deg_t, sun_losses

        self.model.eval()
        preds = []
        with torch.no_grad(), self.autocast():
            for i in range(0, len(self.xv), 256):
                preds.append(self.model(torch.from_numpy(self.xv[i:i + 256]).to(self.device)).float().cpu())
        self.model.train()
        pred, y = torch.cat(preds), torch.from_numpy(self.yv).float()
        err = angular_error_deg_t(pred, y).numpy()
        out = {"score": float(np.median(err)), "val_median_deg": float(np.median(err)),
               "val_mean_deg": float(np.mean(err))}
        if self.cfg.sun_loss == "decoupled":
            out["val_loss"] = out["score"] = float(sun_losses(pred, y, torch.from_numpy(self.upv).float(),
                                                              "decoupled")["total"])
        return out

    def describe(self, epoch, row, best, note):
        score = f"val loss {row['val_loss']:.4f}, " if self.cfg.sun_loss == "decoupled" else ""
        return (f"epoch {epoch}: loss {row['loss']:.3f}, train median {row['train_median_deg']:.1f} deg, {score}val "
                f"median {row['val_median_deg']:.1f} deg (best {best:.4g})")

    def finish(self, run_dir, summary):
        from .checkpoints import export_onnx

        cfg = self.cfg
        onnx_path = export_onnx(self.model, run_dir / "model.onnx", self.size)
        card = {"name": f"sunnet-{cfg.model}", "input_size": self.size, "work_width": cfg.work_width,
                "crops_per_frame_default": CROPS_PER_FRAME, "sun_loss": cfg.sun_loss,
                "val_median_deg": summary["best_metrics"].get("val_median_deg", summary["best"]),
                "val_score": summary["best"], "epochs": summary["epochs"],
                "train_seconds": summary["train_seconds"], "crops_seen": summary["seen"],
                "train_sources": len(self.train_src), "val_sources": len(self.val_src), "stop": summary["stop"],
                "device": summary["device"], "throughput": summary["throughput"],
                "data": [str(d) for d in self.data_dirs]}
        if self.init_record:
            key = "val_score" if cfg.sun_loss == "decoupled" else "val_median_deg"
            card["init_from"] = {**self.init_record, key: summary.get("initial_score")}
        (run_dir / "model.json").write_text(json.dumps(card, indent=2))
        self.log(f"{summary['stop']}; best validation median {card['val_median_deg']:.2f} deg; exported {onnx_path}")
        return card


def train(cfg: TrainSingleConfig, data_dirs, run_dir: str | Path, resume: bool = False, progress: bool = True,
          log=print) -> dict:
    """Train the crop network of the four-stage model; returns its card (run_dir/model.json)."""
    return fit(SingleTask(cfg, data_dirs, progress, log), cfg, data_dirs, run_dir, resume, progress, log)
