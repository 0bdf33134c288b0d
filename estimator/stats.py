"""Statistics of angular errors (the tables and cumulative-error figures of Chapter 4, e.g. Fig. 4.8)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from .core.errors import InputError


@dataclass(frozen=True)
class ErrorStats:
    """Summary of angular errors in degrees."""

    count: int
    median: float
    mean: float
    min: float
    max: float
    std: float

    def as_dict(self) -> dict:
        return asdict(self)

    def row(self, label: str) -> str:
        return (f"{label:<24} n={self.count:<5d} median {self.median:7.2f}  mean {self.mean:7.2f}  "
                f"min {self.min:7.2f}  max {self.max:7.2f}  std {self.std:7.2f}")


def error_stats(errors_deg) -> ErrorStats:
    e = np.asarray(errors_deg, dtype=np.float64).ravel()
    if e.size == 0:
        raise InputError("error statistics: no errors given")
    if not np.all(np.isfinite(e)):
        raise InputError("error statistics: errors contain NaN or infinite values")
    return ErrorStats(int(e.size), float(np.median(e)), float(e.mean()), float(e.min()), float(e.max()),
                      float(e.std()))


def cumulative_curve(errors_deg, max_deg: float = 180.0, steps: int = 361) -> tuple[np.ndarray, np.ndarray]:
    """(thresholds in degrees, fraction of errors <= threshold)."""
    e = np.sort(np.asarray(errors_deg, dtype=np.float64).ravel())
    thr = np.linspace(0.0, max_deg, steps)
    return thr, np.searchsorted(e, thr, side="right") / max(e.size, 1)


def plot_cumulative(curves: dict[str, np.ndarray], out: str | Path, title: str = "Cumulative angular error",
                    max_deg: float = 90.0) -> Path:
    """Write a PNG of cumulative error curves, one per label; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for label, errs in curves.items():
        thr, frac = cumulative_curve(errs, max_deg=max_deg)
        med = float(np.median(errs)) if len(errs) else float("nan")
        ax.plot(thr, frac, label=f"{label} (median {med:.1f}°)")
    ax.set_xlabel("angular error (degrees)")
    ax.set_ylabel("fraction of estimates")
    ax.set_xlim(0, max_deg)
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(title)
    fig.tight_layout()
    from .plots import save_figure

    return save_figure(fig, out)
