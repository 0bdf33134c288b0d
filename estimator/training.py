"""Plumbing shared by the training commands: the run folder, atomic checkpoints, the CSV log, early stopping.

A run folder holds ``config.yaml`` (the resolved configuration), ``log.csv`` (one row per epoch, every loss
term), ``last.pt`` (to resume) and ``best.pt`` (best validation score).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from .errors import InputError


def prepare_run_dir(run_dir: str | Path, resume: bool) -> Path:
    run_dir = Path(run_dir)
    if resume:
        if not (run_dir / "last.pt").is_file():
            raise InputError(f"--resume: {run_dir} holds no last.pt checkpoint")
    elif run_dir.exists() and any(run_dir.iterdir()):
        raise InputError(f"--out: {run_dir} already holds a run; pass --resume to continue it or pick a new folder")
    run_dir.mkdir(parents=True, exist_ok=True)
    return run_dir


def start_run(run_dir: str | Path, resume: bool, section: str, cfg, data_dirs, threads: int, seed: int) -> Path:
    """The common start of a training command: the run folder, torch's threads and seed, and ``config.yaml``
    with the resolved configuration under ``section`` and the data folders."""
    import torch

    from . import config as _cfg

    run_dir = prepare_run_dir(run_dir, resume)
    if threads:
        torch.set_num_threads(threads)
    torch.manual_seed(seed)
    (run_dir / "config.yaml").write_text(_cfg.dump_yaml({section: _cfg.to_dict(cfg),
                                                         "data": [str(d) for d in data_dirs]}))
    return run_dir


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


def resume_run(run_dir: Path, model, opt, stopper: "EarlyStopping", sched=None) -> dict:
    """Load ``last.pt`` of a run into the model, optimiser, scheduler and early stopping; returns the
    checkpoint (its ``state`` and anything else the trainer stored)."""
    ck = load_checkpoint(Path(run_dir) / "last.pt")
    model.load_state_dict(ck["model"])
    opt.load_state_dict(ck["optimizer"])
    if sched is not None:
        sched.load_state_dict(ck["scheduler"])
    stopper.load(ck["early_stopping"])
    return ck


def load_checkpoint(path: Path) -> dict:
    import torch

    return torch.load(path, map_location="cpu", weights_only=False)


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
    """Tracks the best (lowest) validation score and the epochs since it improved."""

    patience: int
    best: float = math.inf
    bad_epochs: int = 0
    history: list = field(default_factory=list)

    def update(self, score: float) -> bool:
        """Record an epoch's score; returns True when it is the best so far."""
        self.history.append(score)
        if score < self.best:
            self.best, self.bad_epochs = score, 0
            return True
        self.bad_epochs += 1
        return False

    @property
    def should_stop(self) -> bool:
        return self.bad_epochs >= self.patience

    def state(self) -> dict:
        return {"best": self.best, "bad_epochs": self.bad_epochs, "history": list(self.history)}

    def load(self, state: dict) -> None:
        self.best, self.bad_epochs, self.history = state["best"], state["bad_epochs"], list(state.get("history", []))


def close_epoch(stopper: EarlyStopping, score: float, save, run_dir: Path, train_seconds: float,
                max_minutes: float) -> str | None:
    """Record the epoch's validation score, write last.pt (and best.pt when it improved) with ``save(path)``,
    and return why training should stop now, or None."""
    improved = stopper.update(score)
    save(Path(run_dir) / "last.pt")
    if improved:
        save(Path(run_dir) / "best.pt")
    if stopper.should_stop:
        return f"early stop: no validation improvement in {stopper.patience} epochs"
    if max_minutes and train_seconds > max_minutes * 60:
        return f"time budget of {max_minutes} min reached"
    return None


class BatchProducer:
    """``steps`` batches made by ``make(step)`` in a background thread, ``queue_size`` ahead of the training
    loop. ``get()`` returns them in order; an exception in ``make`` reaches the loop there, instead of leaving
    it waiting on an empty queue forever."""

    _ERROR = object()

    def __init__(self, make, steps: int, queue_size: int = 4):
        import queue
        import threading

        self._q: queue.Queue = queue.Queue(maxsize=queue_size)

        def run():
            try:
                for step in range(steps):
                    self._q.put(make(step))
            except BaseException as exc:  # noqa: BLE001  (handed to the consumer)
                self._q.put((self._ERROR, exc))

        threading.Thread(target=run, daemon=True).start()

    def get(self):
        item = self._q.get()
        if isinstance(item, tuple) and len(item) == 2 and item[0] is self._ERROR:
            exc = item[1]
            raise RuntimeError(f"making a training batch failed: {type(exc).__name__}: {exc}") from exc
        return item
