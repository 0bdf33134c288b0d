"""How well the cast-shadows cue (:mod:`estimator.core.cast_shadows`) reads the axis of the sun's azimuth, per
scene family: each panorama is cut into a pan, a locked-off plate and eight random views (as
``sunlit eval estimator --paths pan,static,random`` cuts them), and the cue's axis is compared with the true
azimuth (0 to 90 deg; a uniform guess scores 45 deg median).

    python benchmarks/cast_shadows.py data/val-pano data/train-pano-5000 [--count 80] [--classifier CARD]
                                      [--out report.txt]

Two ways to find the shadows' edges are compared: the colour rule alone (the dark side bluer), and the edge
classifier (``sunlit train shadow-edges``; the shipped ``estimator/assets/shadow_edges.json`` or ``--classifier``).
The cue's thresholds were chosen on the park family of the validation footage; the other families are the
training mix's, so they say how far its design carries (the classifier was fitted on other renders of those
families, seeds 95000+, never on these panoramas).
"""

import argparse
import json
import sys
import time

import common  # repository on the path, single-threaded BLAS
import numpy as np


def family_errors(data_dirs, count: int, classifier=None) -> dict:
    from tqdm import tqdm

    from estimator.core.cast_shadows import axial_error_deg, cast_shadow_cue
    from estimator.core.defaults import WORK_WIDTH
    from estimator.core.fusion import cue_poses
    from estimator.evaluate import find_sequences, load_eval_sequence

    seqs = [s for d in data_dirs for s in find_sequences([d])[:count] if s.name.startswith("pano_")]
    out: dict = {}
    for s in tqdm(seqs, desc="cast shadows", unit="panorama"):
        kind = json.loads((s / "meta.json").read_text())["scene"]["kind"]
        for path in ("pan", "static", "random"):
            ev = load_eval_sequence(s, 0, WORK_WIDTH, path)
            poses, R_f = cue_poses(ev.footage)
            t0 = time.perf_counter()
            c = cast_shadow_cue(ev.footage.frames, poses, ev.footage.hfovs, classifier)
            out.setdefault("_seconds", []).append(time.perf_counter() - t0)
            truth = R_f @ np.asarray(ev.truth)
            e = axial_error_deg(c.detail["axis_azimuth_deg"], truth) if c.fired else np.nan
            out.setdefault(kind, []).append((path, float(ev.elevation_deg), e))
    return out


def edges_figure(data_dir, card, out, rows: int = 4) -> str:
    """Held-out frames of the classifier's own renders (every 6th sequence): the edges as the shading and normal
    passes label them (red: a shadow's boundary, blue: not), as the colour rule keeps them and as the classifier
    keeps them (red), side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from estimator import dataset
    from estimator.core.cast_shadows import edge_candidates, shadow_probability
    from estimator.exr import read_exr
    from estimator.footage import load_footage
    from estimator.shadow_edges import HOLDOUT_EVERY, _pool, frame_labels

    seqs = [s for i, s in enumerate(dataset.sequences(data_dir)) if i % HOLDOUT_EVERY == HOLDOUT_EVERY - 1]
    fig, axes = plt.subplots(rows, 3, figsize=(9, 1.9 * rows), dpi=90)
    picked = 0
    for s in seqs:
        fo = load_footage(s, s / "poses.json", work_width=160, warn=lambda m: None)
        f, R, hf = fo.frames[1], fo.poses[1], fo.hfovs[1]
        d = s / "frame_01"
        c = edge_candidates(f, hf, R)
        ok = ~np.isnan(c["psi"])
        if ok.sum() < 400:
            continue
        _, y = frame_labels(f, hf, R, _pool(read_exr(d / "shading.exr"), f.shape[:2]),
                            _pool(read_exr(d / "normal.exr"), f.shape[:2]))
        v, u = c["v"][ok], c["u"][ok]
        keep = {"rule": c["rule"][ok], "classifier": shadow_probability(c["features"][ok], card) >= card["threshold"]}
        panels = [("labels from the passes", y, True)] + [(f"kept by the {k}", m, False) for k, m in keep.items()]
        for ax, (title, m, both) in zip(axes[picked], panels):
            img = f.copy()
            img[v[m], u[m]] = [255, 30, 30]
            if both:
                img[v[~m], u[~m]] = [30, 90, 255]
            ax.imshow(img, interpolation="nearest")
            ax.set_axis_off()
            if picked == 0:
                ax.set_title(title, fontsize=8)
        picked += 1
        if picked == rows:
            break
    fig.suptitle("Shadow edges on the ground, held-out renders (red: a shadow's boundary / kept; blue: not)",
                 fontsize=9)
    fig.tight_layout()
    from PIL import Image

    from estimator.plots import save_figure, save_palette_png

    save_figure(fig, out)
    save_palette_png(Image.open(out), out)
    return f"figure: {out}"


def report_lines(out: dict) -> list[str]:
    lines = ["family        pieces  fired  axis error median  within 15 deg  (sun below 35 deg: median, n)"]
    sec = out.get("_seconds")
    for kind, v in sorted((k, v) for k, v in out.items() if k != "_seconds"):
        e = np.array([x[2] for x in v])
        el = np.array([x[1] for x in v])
        f = ~np.isnan(e)
        low = f & (el < 35)
        med = np.median(e[f]) if f.any() else float("nan")
        lines.append(f"{kind:<13} {len(v):>6} {f.sum():>6} {med:>18.1f} "
                     f"{100 * np.mean(e[f] <= 15) if f.any() else 0:>13.0f} %  "
                     f"({np.median(e[low]) if low.any() else float('nan'):.1f}, {low.sum()})")
    if sec:
        lines.append(f"the cue's time: {1000 * np.median(sec):.0f} ms per piece of 8 frames (median)")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data", nargs="+", help="panorama folders")
    ap.add_argument("--count", type=int, default=80, help="panoramas per folder (default 80)")
    ap.add_argument("--classifier", help="an edge classifier card (default: the shipped one)")
    ap.add_argument("--edges-figure", nargs=2, metavar=("DATA", "PNG"),
                    help="also draw the edges of held-out classifier renders (DATA: the shadow-edge sequences)")
    ap.add_argument("--out", help="also write the report here")
    a = ap.parse_args(argv)
    from estimator.core.inference import shadow_edge_classifier

    card = json.loads(open(a.classifier).read()) if a.classifier else shadow_edge_classifier()
    if a.edges_figure and card is None:
        ap.error("--edges-figure: no edge classifier card ships; give --classifier")
    lines = ["the colour rule:", *report_lines(family_errors(a.data, a.count))]
    if card is not None:
        lines += ["", f"the edge classifier (threshold {card.get('threshold')}):",
                  *report_lines(family_errors(a.data, a.count, card))]
        if a.edges_figure:
            lines.append(edges_figure(a.edges_figure[0], card, a.edges_figure[1]))
    return common.emit(lines, a.out)


if __name__ == "__main__":
    sys.exit(main())
