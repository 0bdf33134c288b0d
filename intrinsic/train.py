"""``sunlit train intrinsic``: Siamese triplet training of the Chapter 3 U-Net (Eq. 3.1 + Eq. 3.2)."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from estimator import config as _cfg
from estimator.core.errors import InputError
from estimator.training import TrainTask, fit, load_checkpoint, split_name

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
    val_every: int = 10  # every 10th triplet (by index) picks best.pt: the validation split
    test_every: int = 10  # indices 5, 15, ...: the test split, never trained on nor chosen with (0: none)
    clip: float = 4.0  # white point of inputs and reconstruction targets (scaled linear); <= 0: targets unclipped
    flip: float = 0.0  # probability of training on a triplet's mirror image (sun x negated)
    seed: int = 0
    threads: int = 0
    device: str = "auto"  # auto (a CUDA GPU when torch sees one), cpu or cuda
    workers: int = 0  # batch-making threads (0: 1 on up to 4 cores, else half the cores, at most 8)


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
    from .losses import supervised_shading_target, total_loss

    outs = [model(x) for x in batch["x"]]  # shared weights: the Siamese branches are one network
    m = batch["mask"]
    A = masked([o[0] for o in outs], m)
    S = masked([o[1] for o in outs], m)
    gt_S = [supervised_shading_target(s, a, cfg.clip) for s, a in zip(batch["S"], batch["A"])]
    return total_loss(A, S, masked(batch["I"], m), [o[2] for o in outs], batch["sun"], cfg.w_recon, cfg.w_light,
                      masked(batch["A"], m), masked(gt_S, m), cfg.w_supervised), outs


class IntrinsicTask(TrainTask):
    """The Chapter 3 U-Net, Siamese on triplets (Eq. 3.1 + Eq. 3.2), validated by the loss on the held-back
    triplets; an epoch is one pass over the training triplets in a fresh order."""

    section = "train_intrinsic"
    columns = ("recon", "L1", "L2", "L3", "L4", "lighting", "supervised", "val_loss", "val_median_deg")
    unit = "triplet"
    queue_size = 2

    def setup(self, resume, log):
        import torch
        from tqdm import tqdm

        from .models import build

        cfg = self.cfg
        folders = find_triplets(self.data_dirs)
        split = {f: split_name(int(f.name.split("_")[1]), cfg.val_every, cfg.test_every) for f in folders}
        self.train_f = [f for f in folders if split[f] == "train"]
        self.val_f = [f for f in folders if split[f] == "validation"]
        if not self.train_f or not self.val_f:
            raise InputError(f"--data: need triplets for a train and a validation split (found {len(folders)})")
        self.model = build(cfg.model, cfg.input_size)
        size = self.model.cfg.input_size
        self.data = {f: load_triplet(f, size, cfg.input, cfg.clip)
                     for f in tqdm(folders, desc="load triplets", disable=not self.progress, leave=False)}
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=cfg.lr)

    def steps(self, epoch):
        return len(range(0, len(self.train_f), self.cfg.batch_size))

    def begin_epoch(self, epoch):
        rng = np.random.default_rng([self.cfg.seed, epoch])
        self.order = [self.train_f[i] for i in rng.permutation(len(self.train_f))]
        self.mirrored = [rng.random() < self.cfg.flip for _ in self.order]
        return ""

    def make_batch(self, epoch, step):
        b = self.cfg.batch_size
        return collate([mirror(self.data[f]) if m else self.data[f]
                        for f, m in zip(self.order[step * b:(step + 1) * b], self.mirrored[step * b:(step + 1) * b])])

    def _to_device(self, batch):
        if self.device.type == "cpu":
            return batch
        return {k: [t.to(self.device) for t in v] if isinstance(v, list) else v.to(self.device) for k, v in batch.items()}

    def train_step(self, batch):
        with self.autocast():
            terms, _ = step_losses(self.model, self._to_device(batch), self.cfg)
        self.optimizer.zero_grad(set_to_none=True)
        terms["total"].backward()
        self.optimizer.step()
        return {k: v.item() for k, v in terms.items()}

    def validate(self):
        import torch

        cfg = self.cfg
        self.model.eval()
        tot, errs = [], []
        with torch.no_grad(), self.autocast():
            for i in range(0, len(self.val_f), cfg.batch_size):
                b = self._to_device(collate([self.data[f] for f in self.val_f[i:i + cfg.batch_size]]))
                terms, outs = step_losses(self.model, b, cfg)
                tot.append(float(terms["total"]))
                for o, t in zip(outs, b["sun"]):
                    sun = o[2].float()
                    c = (sun * t).sum(1) / sun.norm(dim=1).clamp_min(1e-8)
                    errs += list(torch.rad2deg(torch.arccos(c.clamp(-1, 1))).cpu().numpy())
        self.model.train()
        return {"score": float(np.mean(tot)), "val_loss": float(np.mean(tot)), "val_median_deg": float(np.median(errs))}

    def describe(self, epoch, row, best, note):
        return f"epoch {epoch}: loss {row['loss']:.4f}, val loss {row['val_loss']:.4f}, val sun median {row['val_median_deg']:.1f} deg"

    def finish(self, run_dir, summary):
        out = {"stop": summary["stop"], "best_val_loss": summary["best"], "epochs": summary["epochs"],
               "train_triplets": len(self.train_f), "val_triplets": len(self.val_f),
               "train_seconds": summary["train_seconds"], "device": summary["device"],
               "throughput": summary["throughput"]}
        if (run_dir / "best.pt").is_file():
            best, ck = load_model(run_dir / "best.pt")
            out["onnx_max_abs_diff"] = export_onnx(best, run_dir / "model.onnx")
            card = card_of(best, ck["train_config"])
            card["training"] = {**out, "best_epoch": ck["state"]["epoch"], "data": [Path(d).name for d in self.data_dirs],
                                "config": ck["train_config"]}
            (run_dir / "model.json").write_text(json.dumps(card, indent=2))
        (run_dir / "summary.json").write_text(json.dumps(out, indent=2))
        self.log(f"{summary['stop']}; best validation loss {summary['best']:.4f}")
        return out


def train(cfg: TrainIntrinsicConfig, data_dirs, run_dir, resume=False, progress=True, log=print) -> dict:
    """Train the intrinsic U-Net; returns the run's summary (run_dir/summary.json)."""
    return fit(IntrinsicTask(cfg, data_dirs, progress, log), cfg, data_dirs, run_dir, resume, progress, log)


def export_onnx(model, path: Path, batches=(1, 3)) -> float:
    """Export (inputs ``image`` N x 3 x H x W; outputs ``albedo``, ``shading``, ``sun``) with dynamic batch,
    height and width (the network is fully convolutional up to its mean-pooled sun head: H and W multiples of
    2**depth); returns the largest |torch - ONNX Runtime| over random batches of the sizes in ``batches``, the
    first square, the others twice as wide as high."""
    import onnxruntime as ort
    import torch

    model.eval()
    size = model.cfg.input_size
    torch.onnx.export(model, torch.rand(1, 3, size, size), str(path), input_names=["image"],
                      output_names=["albedo", "shading", "sun"],
                      dynamic_axes={"sun": {0: "batch"},
                                    **{k: {0: "batch", 2: "height", 3: "width"} for k in ("image", "albedo", "shading")}},
                      opset_version=17, dynamo=False)
    sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    g = torch.Generator().manual_seed(0)
    worst = 0.0
    for i, n in enumerate(batches):
        x = torch.rand(n, 3, size, size * (1 if i == 0 else 2), generator=g)
        with torch.no_grad():
            ref = [t.numpy() for t in model(x)]
        got = sess.run(None, {"image": x.numpy()})
        worst = max(worst, max(float(np.abs(a - b).max()) for a, b in zip(ref, got)))
    return worst


def card_of(model, train_config: dict) -> dict:
    """What inference needs to know of a model (``infer.IntrinsicModel``): its input kind, size and white point."""
    return {"name": "intrinsic-" + train_config["model"], "model": train_config["model"],
            "input": train_config["input"], "input_size": int(model.cfg.input_size),
            "clip": float(train_config.get("clip", 0.0)),
            "parameters": int(sum(p.numel() for p in model.parameters())),
            "outputs": {"albedo": "N x 3 x H x W", "shading": "N x 3 x H x W (scaled linear)",
                        "sun": "N x 3, camera frame (+X right, +Y up, -Z forward), unnormalised"}}


def load_model(checkpoint: str | Path):
    from .models import build

    ck = load_checkpoint(Path(checkpoint))
    model = build(ck["model_config"], ck["train_config"].get("input_size", 0))
    model.load_state_dict(ck["model"])
    model.eval()
    return model, ck
