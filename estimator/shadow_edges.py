"""``sunlit train shadow-edges``: the cast-shadows cue's edge classifier, fitted on datagen's own passes.

Every strong edge of log luminance below the horizon (:func:`estimator.core.cast_shadows.edge_candidates`) is
labelled from the render's shading and normal passes: a **shadow's boundary** where the shading steps across
the edge as the image does (at least :data:`SHADING_SHARE` of the image's step, the same way) while the surface
is the same on both sides (normals within :data:`SAME_SURFACE_COS`) and level (both normals' world up
component above :data:`LEVEL_UP`: the cue projects every edge onto the ground); anything else is not (an
albedo edge: a kerb, a road's edge, a path through grass; an object's outline; a fold between faces; a
shadow on a wall or a trunk). A small multilayer
perceptron (scikit-learn) learns the label from the frame's pixels alone; its weights go into a JSON card that
:func:`estimator.core.cast_shadows.shadow_probability` reads in pure numpy (the add-on ships it).

The sequences are split by index: every :data:`HOLDOUT_EVERY`-th is held out, and the threshold and the
figures of the card come from those (a validation split of the classifier's own, which chose the threshold, so
its figures flatter it a little; the footage the fusion is validated and tested on is a scene family and a sky
that these renders never use).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .core.cast_shadows import EDGE_FEATURES, SIDE_PX, bilinear, edge_candidates, shadow_probability
from .core.defaults import WORK_WIDTH
from .core.errors import InputError
from .core.morphology import box_mean3

SHADING_SHARE = 0.5  # a shadow's edge: the shading's log step is at least this share of the image's
SAME_SURFACE_COS = 0.97  # ... between two sides whose normals agree this well (one surface)
LEVEL_UP = 0.9  # ... and point this nearly up in the world (the ground, not a wall or a trunk)
HOLDOUT_EVERY = 6  # every 6th sequence is held out to choose the threshold and report
HIDDEN = (32, 16)
MAX_TRAIN = 200_000  # balanced training edges at most (half shadows), drawn at random


def _pool(a: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """A float pass brought to a frame's working-width shape by block means (datagen's frames are an integer
    multiple of the working width)."""
    h, w = shape
    fy, fx = a.shape[0] // h, a.shape[1] // w
    if fy < 1 or fx < 1 or a.shape[0] != fy * h or a.shape[1] != fx * w:
        raise InputError(f"a pass of {a.shape[1]}x{a.shape[0]} pixels is not a multiple of {w}x{h}")
    return a.reshape(h, fy, w, fx, *a.shape[2:]).mean(axis=(1, 3))


def frame_labels(frame_u8, hfov_deg, R, shading, normal) -> tuple[np.ndarray, np.ndarray]:
    """(features, label) of one frame's candidate edges (module docstring); ``shading`` and ``normal`` are the
    render's passes at the frame's size (the normals in camera coordinates, as datagen writes them; ``R``
    turns them to the world)."""
    c = edge_candidates(frame_u8, hfov_deg, R)
    ok = ~np.isnan(c["psi"])
    if not ok.any():
        return np.zeros((0, len(EDGE_FEATURES))), np.zeros(0, bool)
    v, u, ny, nx = (c[k][ok] for k in ("v", "u", "ny", "nx"))
    # the shading pass is not denoised: its log over 3 x 3 pixels
    log_s = box_mean3(np.log(np.maximum(shading[..., :3] @ np.array([0.2126, 0.7152, 0.0722]), 1e-4)))
    step_s = bilinear(log_s, v + SIDE_PX * ny, u + SIDE_PX * nx) - bilinear(log_s, v - SIDE_PX * ny, u - SIDE_PX * nx)
    n = normal[..., :3] / np.maximum(np.linalg.norm(normal[..., :3], axis=-1, keepdims=True), 1e-6)
    # the two sides' normals, unit again after the interpolation (a sky pixel's zero normal stays zero)
    n_lit, n_dark = (a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-6) for a in (
        bilinear(n, v + 2 * SIDE_PX * ny, u + 2 * SIDE_PX * nx), bilinear(n, v - 2 * SIDE_PX * ny, u - 2 * SIDE_PX * nx)))
    same = np.sum(n_lit * n_dark, axis=-1) > SAME_SURFACE_COS
    up = np.asarray(R, dtype=np.float64)[2]  # the world's z of a camera-frame vector
    level = np.minimum(n_lit @ up, n_dark @ up) > LEVEL_UP
    step_i = c["features"][ok, EDGE_FEATURES.index("step")]
    label = same & level & (step_i > 0) & (step_s >= SHADING_SHARE * step_i)
    return c["features"][ok], label


def sequence_samples(seq: Path, work_width: int = WORK_WIDTH) -> tuple[np.ndarray, np.ndarray]:
    """Features and labels of every frame of one rendered sequence with shading and normal passes."""
    from .exr import read_exr
    from .footage import load_footage

    fo = load_footage(seq, seq / "poses.json", work_width=work_width, warn=lambda m: None)
    if fo.skipped:  # a frame's labels must come from its own passes
        raise InputError(f"{seq}: unreadable frame {fo.skipped[0][0]} ({fo.skipped[0][1]})")
    X, y = [], []
    for f, R, hf, name in zip(fo.frames, fo.poses, fo.hfovs, fo.names):
        d = seq / Path(name).parent
        if not (d / "shading.exr").is_file() or not (d / "normal.exr").is_file():
            raise InputError(f"{d}: no shading.exr and normal.exr (render with image.normal: true; "
                             "estimator/recipes/shadow-edge-sequences.yaml)")
        shp = f.shape[:2]
        xs, ys = frame_labels(f, hf, R, _pool(read_exr(d / "shading.exr"), shp), _pool(read_exr(d / "normal.exr"), shp))
        X.append(xs)
        y.append(ys)
    return np.concatenate(X), np.concatenate(y)


def _scores(p: np.ndarray, y: np.ndarray, t: float) -> dict:
    k = p >= t
    tp = float(np.sum(k & y))
    prec = tp / max(k.sum(), 1)
    rec = tp / max(y.sum(), 1)
    return {"threshold": t, "precision": prec, "recall": rec, "f1": 2 * prec * rec / max(prec + rec, 1e-9),
            "kept": float(k.mean())}


def train_shadow_edges(data_dirs, out: Path, seed: int = 0, progress: bool = True, log=print) -> dict:
    """Fit the classifier on the sequences of ``data_dirs`` and write its card to ``out`` (a .json path)."""
    from sklearn.neural_network import MLPClassifier
    from tqdm import tqdm

    from . import dataset
    from .eval_fused import data_provenance

    seqs = [s for d in data_dirs for s in dataset.sequences(Path(d))]
    if len(seqs) < 2 * HOLDOUT_EVERY:
        raise InputError(f"--data: {len(seqs)} sequences; the classifier needs at least {2 * HOLDOUT_EVERY}")
    t0 = time.perf_counter()
    parts = {"train": ([], []), "holdout": ([], [])}
    for i, s in enumerate(tqdm(seqs, desc="shadow edges", unit="seq", disable=not progress)):
        X, y = sequence_samples(s)
        part = parts["holdout" if i % HOLDOUT_EVERY == HOLDOUT_EVERY - 1 else "train"]
        part[0].append(X)
        part[1].append(y)
    (Xt, yt), (Xh, yh) = ((np.concatenate(a), np.concatenate(b)) for a, b in parts.values())
    mean, scale = Xt.mean(0), Xt.std(0) + 1e-9
    rng = np.random.default_rng(seed)
    # balance: every shadow edge and as many others, drawn at random
    pos, neg = np.nonzero(yt)[0], np.nonzero(~yt)[0]
    half = min(len(pos), len(neg), MAX_TRAIN // 2)
    if half == 0:
        raise InputError(f"--data: the training sequences hold {len(pos)} shadow edges and {len(neg)} others; "
                         "the classifier needs both")
    idx = rng.permutation(np.concatenate([rng.choice(pos, half, replace=False), rng.choice(neg, half, replace=False)]))
    clf = MLPClassifier(hidden_layer_sizes=HIDDEN, alpha=1e-3, max_iter=300, early_stopping=True,
                        random_state=seed).fit((Xt[idx] - mean) / scale, yt[idx])
    card = {
        "kind": "shadow-edge classifier", "features": list(EDGE_FEATURES), "mean": mean.tolist(),
        "scale": scale.tolist(),
        "layers": [{"W": W.tolist(), "b": b.tolist()} for W, b in zip(clf.coefs_, clf.intercepts_)],
        "labels": {"shading_share": SHADING_SHARE, "same_surface_cos": SAME_SURFACE_COS, "level_up": LEVEL_UP},
    }
    p = shadow_probability(Xh, card)
    grid = [_scores(p, yh, t) for t in np.arange(0.3, 0.96, 0.05)]
    best = max(grid, key=lambda s: s["f1"])
    rule = Xh[:, EDGE_FEATURES.index("bluer")] > 0.6
    from sklearn.metrics import roc_auc_score

    card.update({
        "threshold": round(float(best["threshold"]), 2),
        "holdout": {**best, "auc": float(roc_auc_score(yh, p)) if 0 < yh.sum() < len(yh) else None, "rule_precision": float(np.mean(yh[rule])) if rule.any() else None,
                    "rule_recall": float(np.sum(yh & rule) / max(yh.sum(), 1)),
                    "base_rate": float(yh.mean()), "edges": int(len(yh))},
        "train_edges": int(len(yt)), "train_shadow_share": float(yt.mean()),
        "data": data_provenance(data_dirs), "sequences": len(seqs), "holdout_every": HOLDOUT_EVERY,
        "seconds": round(time.perf_counter() - t0, 1),
    })
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(card, indent=1))
    tmp.replace(out)
    h = card["holdout"]
    log(f"shadow edges: {len(yt)} training edges ({100 * yt.mean():.0f} % shadows), held out {h['edges']}: "
        f"AUC {h['auc'] or float('nan'):.3f}, precision {100 * h['precision']:.0f} %, recall {100 * h['recall']:.0f} % at threshold "
        f"{card['threshold']} (the rule: {100 * (h['rule_precision'] or 0):.0f} % / {100 * h['rule_recall']:.0f} %; "
        f"base rate {100 * h['base_rate']:.0f} %) -> {out}")
    return card
