"""Pictures people would rather look at than read: estimates on the sky dome."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .core.geometry import elevation_azimuth

# what matplotlib writes with the Agg backend and Pillow, checked before the work (``--plot``)
PLOT_SUFFIXES = {".png", ".pdf", ".svg", ".svgz", ".eps", ".ps", ".jpg", ".jpeg", ".tif", ".tiff", ".webp"}


def save_figure(fig, out: str | Path) -> Path:
    """Lay out, write (creating the folder) and close a matplotlib figure."""
    import matplotlib.pyplot as plt

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def save_palette_png(image, out: str | Path, colors: int = 256) -> Path:
    """Write an RGB picture (an array or a PIL image) as a palette PNG of ``colors`` colours: renders and
    grids of them keep their look at a third to a quarter of the bytes, which keeps committed reports small."""
    from PIL import Image

    img = image if isinstance(image, Image.Image) else Image.fromarray(np.asarray(image))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    img.convert("RGB").quantize(colors=colors, method=Image.Quantize.MEDIANCUT).save(out, optimize=True)
    return out


def _polar(ax, v, **kw):
    el, az = elevation_azimuth(np.atleast_2d(v))
    ax.scatter(np.radians(az), 90 - el, **kw)


def draw_sky_dome(ax, result, truth=None, legend_cols: int = 2) -> None:
    """On a polar axis (zenith at the centre, north up, east right): every crop, every frame's spatial
    estimate, the sequence result, and the truth when known."""
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    _polar(ax, np.concatenate([f.crops_world for f in result.frames]), s=5, c="0.6", alpha=0.5, label="crops")
    _polar(ax, np.stack([f.sun_world for f in result.frames]), s=36, c="tab:blue", label="frames (spatial)")
    _polar(ax, result.sun_world, s=180, c="tab:orange", marker="*", edgecolors="k", label="result")
    if truth is not None:
        _polar(ax, truth, s=150, facecolors="none", edgecolors="tab:red", linewidths=2, label="truth")
    ax.set_rlim(0, 100)
    ax.set_rticks([0, 30, 60, 90])
    ax.set_yticklabels(["90°", "60°", "30°", "0°"], fontsize=7)
    ax.legend(loc="lower left", bbox_to_anchor=(-0.12, -0.14), fontsize=8, ncol=legend_cols)


def plot_sequence_estimate(result, out: str | Path, truth=None, title: str | None = None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(6, 6), dpi=110)
    ax = fig.add_subplot(projection="polar")
    draw_sky_dome(ax, result, truth)
    ax.set_title(title or f"sun: elevation {result.elevation_deg:.1f}°, azimuth {result.azimuth_deg:.1f}°, "
                          f"spread {result.spread_deg:.1f}°", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, out)


def plot_training_log(log_csv: str | Path, out: str | Path, panels: dict[str, list[str]], x: str = "epoch") -> Path:
    """A trainer's log.csv as curves: one panel per entry of ``panels`` (title -> columns; columns the log
    lacks are left out)."""
    import csv

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(log_csv, newline="") as fh:
        rows = list(csv.DictReader(fh))
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 3.6), dpi=120, squeeze=False)
    for ax, (title, cols) in zip(axes[0], panels.items()):
        for c in cols:
            pts = [(float(r[x]), float(r[c])) for r in rows if r.get(c) not in (None, "")]
            if pts:
                ax.plot(*zip(*pts), marker=".", label=c)
        ax.set_xlabel(x)
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out)
