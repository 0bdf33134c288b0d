"""The one training loop of the three trainers, and its plumbing: the run folder, the device, atomic
checkpoints, resume with a configuration check, the batch producer, early stopping, the time budget and the
CSV log.

A trainer is a :class:`TrainTask`: its model, optimiser, batches, step, validation and export. :func:`fit`
runs it. A run folder holds ``config.yaml`` (the resolved configuration), ``log.csv`` (one row per epoch,
every loss term), ``last.pt`` (to resume) and ``best.pt`` (best validation score).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from .cli_args import add_train_arguments  # noqa: F401  (where it lived before)
from .core.errors import InputError

# what a run writes before its first checkpoint: without last.pt beside them they hold nothing to resume
START_FILES = ("config.yaml", "log.csv")


def prepare_run_dir(run_dir: str | Path, resume: bool) -> Path:
    """The run folder: empty or new for a fresh run (leftovers of a run that stopped before its first checkpoint,
    only :data:`START_FILES`, are cleared), holding last.pt for ``resume``."""
    run_dir = Path(run_dir)
    if resume:
        if not (run_dir / "last.pt").is_file():
            raise InputError(f"--resume: {run_dir} holds no last.pt checkpoint")
    elif run_dir.exists() and any(run_dir.iterdir()):
        if _only_start_files(run_dir):
            _remove_start_files(run_dir)
        else:
            raise InputError(f"--out: {run_dir} already holds a run; pass --resume to continue it or pick a new "
                             f"folder")
    run_dir.mkdir(parents=True, exist_ok=True)
    return run_dir


def _only_start_files(run_dir: Path) -> bool:
    """True when ``run_dir`` holds only what a run writes before its first checkpoint, its config.yaml being a
    run's (with the data folders recorded), not some other file of that name."""
    import yaml

    if not {p.name for p in run_dir.iterdir()} <= set(START_FILES):
        return False
    try:
        was = yaml.safe_load((run_dir / "config.yaml").read_text()) if (run_dir / "config.yaml").is_file() else {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return False
    return isinstance(was, dict) and (not was or "data" in was)


def _remove_start_files(run_dir: Path) -> None:
    for name in START_FILES:
        (run_dir / name).unlink(missing_ok=True)


def abandon_fresh_run(run_dir: str | Path, created: bool) -> None:
    """After a fresh run failed before its first checkpoint: remove what it wrote (config.yaml, log.csv, and the
    folder when the run created it), so that the corrected command is not refused as "already holds a run"."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir() or (run_dir / "last.pt").exists():
        return
    _remove_start_files(run_dir)
    if created and not any(run_dir.iterdir()):
        run_dir.rmdir()


# keys that describe the machine or the session, not the run: --resume may change them (e.g. a larger time
# budget to continue a run its budget stopped)
RESUMABLE_KEYS = ("threads", "device", "workers", "max_minutes")


def start_run(run_dir: str | Path, resume: bool, section: str, cfg, data_dirs, threads: int, seed: int) -> Path:
    """The common start of a training command: the run folder, torch's threads and seed, and ``config.yaml``
    with the resolved configuration under ``section`` and the data folders. ``--resume`` with another
    configuration or other data than the run's is refused (only RESUMABLE_KEYS may differ)."""
    import torch

    from . import config as _cfg

    run_dir = prepare_run_dir(run_dir, resume)
    if threads:
        torch.set_num_threads(threads)
    torch.manual_seed(seed)
    now = {section: _cfg.to_dict(cfg), "data": [str(d) for d in data_dirs]}
    path = run_dir / "config.yaml"
    if resume and path.is_file():
        import yaml

        was = yaml.safe_load(path.read_text()) or {}
        changed = sorted(k for k in set(was.get(section, {})) | set(now[section])
                         if k not in RESUMABLE_KEYS and was.get(section, {}).get(k) != now[section].get(k))
        if was.get("data") != now["data"]:
            changed.append("--data")
        if changed:
            raise InputError(f"--resume: {run_dir} was started with another configuration ({', '.join(changed)} "
                             "differ from its config.yaml); resume with the same settings or start a new --out")
    path.write_text(_cfg.dump_yaml(now))
    return run_dir


def resolve_device(name: str = "auto"):
    """``auto`` (a CUDA GPU when torch sees one, else the CPU), ``cpu`` or ``cuda``, as a torch device."""
    import torch

    if name not in ("auto", "cpu", "cuda"):
        raise InputError(f"--device: {name!r} is not one of auto, cpu, cuda")
    if name == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda: torch sees no CUDA GPU here (use --device auto or cpu)")
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(name)


def loader_workers(requested: int = 0) -> int:
    """Batch-making threads: ``requested``, or by default one on a small machine and up to 8 on a big one
    (half the cores, the other half for torch)."""
    if requested > 0:
        return requested
    cores = os.cpu_count() or 1
    return 1 if cores <= 4 else min(8, cores // 2)


def split_name(index: int, val_every: int, test_every: int = 0) -> str:
    """``validation`` for every ``val_every``-th index (it picks the best epoch), ``test`` for the indices
    half-way between (``test_every`` > 0: reported once, never trained on nor chosen with), else ``train``."""
    if index % val_every == 0:
        return "validation"
    if test_every and index % test_every == test_every // 2:
        return "test"
    return "train"


def split_by_index(indexed: list, val_every: int) -> tuple[list, list]:
    """(train, validation) of ``(sample index, item)`` pairs: every ``val_every``-th index is held back."""
    train = [s for i, s in indexed if i % val_every != 0]
    val = [s for i, s in indexed if i % val_every == 0]
    if not train or not val:
        raise InputError(f"--data: need at least {val_every + 1} samples for a train and a validation split "
                         f"(found {len(indexed)})")
    return train, val


def save_checkpoint(path: Path, payload: dict) -> None:
    import torch

    tmp = path.with_suffix(".tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def load_checkpoint(path, what: str = "training checkpoint") -> dict:
    """A ``.pt`` checkpoint (a path or a file-like object) loaded without running code from it
    (``torch.load(weights_only=True)``: tensors and plain data only). A user's ``--model x.pt`` goes through
    here, so a file built to run code on unpickling is refused, as a ModelError, not run. The project's own
    checkpoints hold nothing else."""
    import pickle

    import torch

    from .core.errors import ModelError

    if isinstance(path, (str, Path)) and not Path(path).is_file():
        raise ModelError(f"{path}: no such {what}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, AttributeError, ValueError) as exc:
        name = getattr(path, "name", path)
        why = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        if "weights only" in why.lower() or "weights_only" in str(exc):  # torch's advice to load it unsafely: not ours
            why = "it holds more than tensors and plain data, or is not a torch file at all"
        raise ModelError(f"{name}: not a readable {what} (sunlit loads .pt files as tensors and plain data "
                         f"only; {why})") from exc


class CsvLog:
    """Appends one row per epoch; the header is written once, so a resumed run continues the same file."""

    def __init__(self, path: Path, columns: list[str]):
        self.path = Path(path)
        new = not self.path.exists()
        self.f = open(self.path, "a", newline="")
        self.w = csv.DictWriter(self.f, fieldnames=columns, extrasaction="ignore")
        if new:
            self.w.writeheader()

    def row(self, **values) -> None:
        self.w.writerow({k: (f"{v:.5g}" if isinstance(v, float) else v) for k, v in values.items()})
        self.f.flush()

    def close(self) -> None:
        self.f.close()


@dataclass
class EarlyStopping:
    """Tracks the best (lowest) validation score, that epoch's validation metrics and the epochs since it
    improved."""

    patience: int
    best: float = math.inf
    bad_epochs: int = 0
    history: list = field(default_factory=list)
    best_metrics: dict = field(default_factory=dict)

    def update(self, score: float, metrics: dict | None = None) -> bool:
        """Record an epoch's score (and its metrics); returns True when it is the best so far."""
        self.history.append(score)
        if score < self.best:
            self.best, self.bad_epochs, self.best_metrics = score, 0, dict(metrics or {})
            return True
        self.bad_epochs += 1
        return False

    @property
    def should_stop(self) -> bool:
        return self.bad_epochs >= self.patience

    def state(self) -> dict:
        return {"best": self.best, "bad_epochs": self.bad_epochs, "history": list(self.history),
                "best_metrics": dict(self.best_metrics)}

    def load(self, state: dict) -> None:
        self.best, self.bad_epochs, self.history = state["best"], state["bad_epochs"], list(state.get("history", []))
        self.best_metrics = dict(state.get("best_metrics", {}))


def close_epoch(stopper: EarlyStopping, metrics: dict, save, run_dir: Path, train_seconds: float,
                max_minutes: float) -> str | None:
    """Record the epoch's validation metrics (``score`` decides), write last.pt (and best.pt when it improved)
    with ``save(path)``, and return why training should stop now, or None."""
    improved = stopper.update(metrics["score"], metrics)
    save(Path(run_dir) / "last.pt")
    if improved:
        save(Path(run_dir) / "best.pt")
    if stopper.should_stop:
        return f"early stop: no validation improvement in {stopper.patience} epochs"
    if max_minutes and train_seconds > max_minutes * 60:
        return f"time budget of {max_minutes} min reached"
    return None


class BatchProducer:
    """``steps`` batches made by ``make(step)`` in ``workers`` background threads, ``queue_size`` ahead of the
    training loop. ``get()`` returns them in step order whatever the workers (a batch depends on its step
    alone); an exception in ``make`` reaches the loop there, instead of leaving it waiting forever."""

    _ERROR = object()

    def __init__(self, make, steps: int, queue_size: int = 4, workers: int = 1):
        import queue
        import threading
        from concurrent.futures import ThreadPoolExecutor

        self._q: queue.Queue = queue.Queue(maxsize=queue_size)

        def run():
            try:
                if workers <= 1:
                    for step in range(steps):
                        self._q.put(make(step))
                    return
                with ThreadPoolExecutor(workers) as pool:
                    ahead: list = []
                    for step in range(steps):
                        ahead.append(pool.submit(make, step))
                        if len(ahead) > workers:
                            self._q.put(ahead.pop(0).result())
                    for f in ahead:
                        self._q.put(f.result())
            except BaseException as exc:  # noqa: BLE001  (handed to the consumer)
                self._q.put((self._ERROR, exc))

        threading.Thread(target=run, daemon=True).start()

    def get(self):
        item = self._q.get()
        if isinstance(item, tuple) and len(item) == 2 and item[0] is self._ERROR:
            exc = item[1]
            raise RuntimeError(f"making a training batch failed: {type(exc).__name__}: {exc}") from exc
        return item


# ------------------------------------------------------------------------------------------ the commands


def run_train_command(args, load_config, train) -> int:
    """``sunlit train <model>``: check --out, read the configuration (--device over its ``device``), train."""
    import sys
    from dataclasses import replace

    from .outputs import check_distinct, check_output_dir

    out = check_output_dir(args.out, "--out")
    check_distinct([(out / name, "--out") for name in (*START_FILES, "last.pt", "best.pt", "model.onnx", "model.json",
                                                       "summary.json")],
                   [(args.config, "CONFIG")] if args.config else [])
    for d in args.data:
        if os.path.realpath(d) == str(out):
            raise InputError(f"--out: {args.out} is also a --data folder; write the run into a folder of its own")
    cfg = load_config(args.config, args.preset)
    if args.device:
        cfg = replace(cfg, device=args.device)
    train(cfg, args.data, args.out, args.resume, log=lambda m: print(m, file=sys.stderr))
    return 0


# ------------------------------------------------------------------------------------------ the loop


class TrainTask:
    """What a trainer plugs into :func:`fit`. Set in ``setup``: ``model``, ``optimizer`` and (optionally)
    ``scheduler``. ``fit`` sets ``device`` before ``setup`` and ``state`` (epoch, train_seconds, ...) before
    the loop."""

    section = "train"  # config.yaml section
    columns: tuple[str, ...] = ()  # log.csv columns besides epoch, lr, loss, train_median_deg, throughput, ...
    unit = "item"  # what one step's ``items_per_step`` counts (crops, sequences, triplets)
    items_per_step = 1
    queue_size = 4
    model = optimizer = scheduler = None
    device = None
    init_record: dict | None = None  # set by a fine-tuning setup (init_from): fit validates before the first epoch

    def __init__(self, cfg, data_dirs, progress: bool = True, log=print):
        self.cfg, self.data_dirs, self.progress, self.log = cfg, data_dirs, progress, log
        self.state: dict = {}  # per task, never shared between instances (fit fills it)
        self.items_per_step = int(getattr(cfg, "batch_size", 1))

    def setup(self, resume: bool, log) -> None:
        raise NotImplementedError

    def restore(self, checkpoint: dict) -> None:
        """Extra state of a resumed run (``checkpoint`` is last.pt)."""

    def steps(self, epoch: int) -> int:
        raise NotImplementedError

    def begin_epoch(self, epoch: int) -> str:
        """Prepare an epoch (runs before its batches are made); returns a note for the epoch's log line."""
        return ""

    def make_batch(self, epoch: int, step: int):
        """The batch of (epoch, step) as numpy arrays; runs in the producer threads."""
        raise NotImplementedError

    def train_step(self, batch) -> dict:
        """One optimisation step; returns its loss terms as floats (``total`` included) and optionally
        ``errors``, the batch's angular errors in degrees (for the train median)."""
        raise NotImplementedError

    def validate(self) -> dict:
        """Validation metrics; ``score`` (lower is better) drives early stopping and best.pt."""
        raise NotImplementedError

    def checkpoint_extra(self) -> dict:
        return {}

    def describe(self, epoch: int, row: dict, best: float, note: str) -> str:
        return (f"epoch {epoch}{note}: loss {row['loss']:.4g}, validation {row.get('score', float('nan')):.4g} "
                f"(best {best:.4g})")

    def finish(self, run_dir: Path, summary: dict) -> dict:
        """Export the best model (loaded into ``self.model``, on the CPU) and write its card; returns it."""
        raise NotImplementedError

    def autocast(self):
        """Mixed precision (bfloat16) on a GPU; nothing on the CPU, where training is exactly fp32."""
        import contextlib

        import torch

        if self.device is not None and self.device.type == "cuda":
            return torch.autocast("cuda", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def to_device(self, *arrays):
        import torch

        return [torch.as_tensor(a).to(self.device, non_blocking=True) for a in arrays]


def fit(task: TrainTask, cfg, data_dirs, run_dir: str | Path, resume: bool = False, progress: bool = True,
        log=print) -> dict:
    """Run ``task`` under ``cfg`` (its epochs, patience, max_minutes, seed, threads, device, workers): the run
    folder, resume, the epochs with their producer threads and progress bar, validation, the CSV log,
    checkpoints, early stopping and the time budget, then the export of best.pt. Returns the task's card.
    A fresh run that fails (or is interrupted) before its first checkpoint leaves nothing behind that would
    block the corrected command."""
    created = not Path(run_dir).exists()
    started: list = []
    try:
        return _fit(task, cfg, data_dirs, run_dir, resume, progress, log, started)
    except BaseException:
        if started and not resume:
            abandon_fresh_run(run_dir, created)
        raise


def _fit(task: TrainTask, cfg, data_dirs, run_dir, resume: bool, progress: bool, log, started: list) -> dict:
    import time

    import numpy as np
    import torch
    from tqdm import tqdm

    from . import config as _cfg

    run_dir = start_run(run_dir, resume, task.section, cfg, data_dirs, cfg.threads, cfg.seed)
    started.append(run_dir)  # from here on, this run's own files are in run_dir
    task.device = resolve_device(getattr(cfg, "device", "cpu"))
    workers = loader_workers(getattr(cfg, "workers", 0))
    task.setup(resume, log)
    task.model.to(task.device)
    task.state = {"epoch": 0, "train_seconds": 0.0, "seen": 0}
    if task.init_record and not resume:  # fine-tuning: where the starting network stands on the validation split
        task.state["initial_score"] = task.validate()["score"]
        task.model.train()
        log(f"before training: validation {task.state['initial_score']:.4g} (the init_from network)")
    stopper = EarlyStopping(cfg.patience)
    if resume:
        ck = load_checkpoint(run_dir / "last.pt")
        task.model.load_state_dict(ck["model"])
        task.optimizer.load_state_dict(ck["optimizer"])
        if task.scheduler is not None and ck.get("scheduler") is not None:
            task.scheduler.load_state_dict(ck["scheduler"])
        stopper.load(ck["early_stopping"])
        task.state = {"seen": 0, **ck["state"]}
        task.restore(ck)
        log(f"resumed {run_dir} at epoch {task.state['epoch']}")
    cols = ["epoch", "lr", "loss", *task.columns, "train_median_deg", f"{task.unit}s_per_s", "train_seconds"]
    logger = CsvLog(run_dir / "log.csv", cols)

    def save(path):
        save_checkpoint(path, {"model": task.model.state_dict(), "optimizer": task.optimizer.state_dict(),
                               "scheduler": task.scheduler.state_dict() if task.scheduler is not None else None,
                               "state": task.state, "early_stopping": stopper.state(),
                               "model_config": cfg.model, "train_config": _cfg.to_dict(cfg), **task.checkpoint_extra()})

    stop_reason, rate = "epochs done", float("nan")
    try:
        while task.state["epoch"] < cfg.epochs:
            epoch = task.state["epoch"]
            note = task.begin_epoch(epoch)
            n = task.steps(epoch)
            q = BatchProducer(lambda step, e=epoch: task.make_batch(e, step), n, task.queue_size, workers)
            sums: dict[str, float] = {}
            errs = []
            t0 = time.perf_counter()
            bar = tqdm(range(n), desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="step", disable=not progress,
                       leave=False, dynamic_ncols=True)
            for step in bar:
                terms = task.train_step(q.get())
                if "errors" in terms:
                    errs.append(np.asarray(terms.pop("errors")))
                for k, v in terms.items():
                    sums[k] = sums.get(k, 0.0) + float(v)
                if step % 5 == 0:
                    post = {"loss": f"{sums['total'] / (step + 1):.3f}"}
                    if errs:
                        post["med"] = f"{np.median(np.concatenate(errs)):.1f}°"
                    bar.set_postfix(post)
            dt = time.perf_counter() - t0
            task.state["train_seconds"] += dt
            task.state["seen"] = task.state.get("seen", 0) + n * task.items_per_step
            metrics = task.validate()
            task.state["epoch"] = epoch + 1
            rate = n * task.items_per_step / dt
            lr = float(task.optimizer.param_groups[-1]["lr"])
            row = {"epoch": epoch + 1, "lr": lr, "loss": sums["total"] / n,
                   **{k: v / n for k, v in sums.items() if k != "total"}, **metrics,
                   "train_median_deg": float(np.median(np.concatenate(errs))) if errs else float("nan"),
                   f"{task.unit}s_per_s": rate, "train_seconds": task.state["train_seconds"]}
            logger.row(**row)
            reason = close_epoch(stopper, metrics, save, run_dir, task.state["train_seconds"], cfg.max_minutes)
            log(task.describe(epoch + 1, row, stopper.best, note) + f", {rate:.3g} {task.unit}s/s")
            if reason:
                stop_reason = reason
                break
    finally:
        logger.close()
    if (run_dir / "best.pt").is_file():
        task.model.load_state_dict(load_checkpoint(run_dir / "best.pt")["model"])
    task.model.cpu().eval()
    summary = {"stop": stop_reason, "best": stopper.best, "best_metrics": stopper.best_metrics,
               "epochs": task.state["epoch"],
               "train_seconds": task.state["train_seconds"], "seen": task.state.get("seen", 0),
               "initial_score": task.state.get("initial_score"),
               "device": torch.cuda.get_device_name(task.device) if task.device.type == "cuda" else "cpu",
               "throughput": f"{rate:.3g} {task.unit}s/s (last epoch)"}
    return task.finish(run_dir, summary)
