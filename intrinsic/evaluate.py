"""``sunlit eval intrinsic`` and ``sunlit decompose``.

Per dataset: the Table 3.1 statistics of the sun direction (median, mean, min, max angular error), the
decomposition errors against the ground-truth passes (scale-invariant MSE and local MSE for albedo and
shading, on geometry pixels), a naive baseline (always the training split's mean camera-frame sun), and a PNG
grid of image / predicted albedo / predicted shading / ground truth.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from estimator import dataset
from estimator.core.crops import srgb_encode
from estimator.core.errors import InputError
from estimator.core.geometry import angular_error_deg
from estimator.outputs import PendingOutputs
from estimator.plots import plot_training_log, save_palette_png
from estimator.stats import error_stats, plot_cumulative

from estimator.training import split_name

from .data import find_triplets, load_triplet


def _to_u8(chw: np.ndarray, scale: float = 1.0) -> np.ndarray:
    return (srgb_encode(np.transpose(chw, (1, 2, 0)) * scale) * 255).astype(np.uint8)


def _ref_sun(folder: Path) -> np.ndarray:
    return np.asarray(json.loads((folder / "ref" / "meta.json").read_text())["sun_camera"], dtype=np.float64)


ELEVATION_BANDS = {"el < 15": (-90.0, 15.0), "15 <= el < 35": (15.0, 35.0), "el >= 35": (35.0, 91.0)}


def evaluate(checkpoint, data_dirs, out_dir="eval-intrinsic", grid_samples: int = 4) -> dict:
    import torch

    from .losses import local_mse, si_mse
    from .train import load_model

    model, ck = load_model(checkpoint)
    input_kind = ck["train_config"]["input"]
    val_every = ck["train_config"]["val_every"]
    test_every = ck["train_config"].get("test_every", 0)
    size = model.cfg.input_size
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    report = {}
    lines = [f"intrinsic model {ck['model_config']} ({checkpoint}), input {input_kind}"]
    # test: never trained on nor chosen with; validation: picked best.pt (a validation figure); train
    reported = "test" if test_every else "validation"  # what the curves and the baseline report
    splits = {d: {s: [f for f in find_triplets([d]) if split_name(int(f.name.split("_")[1]), val_every, test_every) == s]
                  for s in ("test", "validation", "train")} for d in data_dirs}
    # The naive baseline: always answer the mean camera-frame sun of the training split of every dataset given.
    train_suns = [_ref_sun(f) for d in data_dirs for f in splits[d]["train"]]
    mean_sun = np.mean(train_suns, axis=0) if train_suns else np.array([0.0, 1.0, 0.0])
    mean_sun /= max(float(np.linalg.norm(mean_sun)), 1e-9)
    with PendingOutputs() as pending:  # the report's files land together, or none does
        put = pending.in_folder(out)
        errs_by_key, base_held_back = {}, []
        for d in data_dirs:
            for split, fs in splits[d].items():
                if not fs:
                    continue
                errs, truths, elevations = [], [], []
                m = {"albedo_si_mse": [], "shading_si_mse": [], "albedo_lmse": [], "shading_lmse": []}
                grid = []
                for f in fs:
                    t = load_triplet(f, size, input_kind, ck["train_config"].get("clip", 0.0))
                    with torch.no_grad():
                        x = torch.from_numpy(t["x"][0])[None]
                        A, S, v = model(x)
                    mask = torch.from_numpy(t["mask"])[None].float()
                    gA, gS = torch.from_numpy(t["A"][0])[None], torch.from_numpy(t["S"][0])[None]
                    m["albedo_si_mse"].append(float(si_mse(A, gA, mask)))
                    m["shading_si_mse"].append(float(si_mse(S, gS, mask)))
                    m["albedo_lmse"].append(float(local_mse(A, gA, max(size // 14, 4), mask)))
                    m["shading_lmse"].append(float(local_mse(S, gS, max(size // 14, 4), mask)))
                    errs.append(float(angular_error_deg(v[0].numpy(), t["sun"][0])))
                    truths.append(t["sun"][0])
                    sw = np.asarray(dataset.read_meta(f / dataset.TRIPLET_VIEWS[0])["sun_world"], dtype=np.float64)
                    elevations.append(float(np.degrees(np.arcsin(np.clip(sw[2] / np.linalg.norm(sw), -1, 1)))))
                    if len(grid) < grid_samples:
                        row = [_to_u8(t["I"][0]), _to_u8(A[0].numpy()), _to_u8(S[0].numpy(), 0.5), _to_u8(gA[0].numpy()),
                               _to_u8(gS[0].numpy(), 0.5)]
                        grid.append(np.concatenate(row, axis=1))
                key = f"{Path(d).name}/{split}"
                st = error_stats(errs)
                errs_by_key[key] = errs
                base_errs = angular_error_deg(np.array(truths), mean_sun)
                base = error_stats(base_errs)
                if split == reported:
                    base_held_back.append(base_errs)
                el = np.asarray(elevations)
                bands = {name: np.asarray(errs)[(el >= lo) & (el < hi)] for name, (lo, hi) in ELEVATION_BANDS.items()}
                report[key] = {"sun": st.as_dict(), "sun_mean_baseline": base.as_dict(),
                               "sun_by_elevation": {b: {"n": int(len(e)), "median": float(np.median(e)) if len(e) else None}
                                                    for b, e in bands.items()},
                               **{k: float(np.mean(v)) for k, v in m.items()}, "triplets": len(fs)}
                lines.append(st.row(key) + f"  (mean-sun baseline median {base.median:.2f})   "
                             + "  ".join(f"{k} {np.mean(v):.4f}" for k, v in m.items()))
                lines.append("    sun by elevation (median, n): " + ", ".join(
                    f"{b} {v['median']:.1f} ({v['n']})" if v["n"] else f"{b} - (0)"
                    for b, v in report[key]["sun_by_elevation"].items()))
                if grid:
                    png = out / f"grid_{Path(d).name}_{split}.png"
                    save_palette_png(np.concatenate(grid, axis=0), put(png.name))
                    lines.append(f"  grid (image | albedo | shading | GT albedo | GT shading): {png}")
        curves = {key: np.asarray(e) for key, e in errs_by_key.items() if key.endswith("/" + reported)}
        if base_held_back:
            curves[f"mean-sun baseline, {reported}"] = np.concatenate(base_held_back)
        plot_cumulative(curves, put("cumulative_error.png"), f"Sun direction, {reported} triplets", 180.0)
        lines.append(f"  cumulative error: {out / 'cumulative_error.png'}")
        log_csv = Path(checkpoint).parent / "log.csv"
        if log_csv.is_file():
            plot_training_log(log_csv, put("training_curves.png"),
                              {"losses": ["loss", "val_loss", "recon", "lighting"],
                               "sun, validation split": ["val_median_deg"]})
            lines.append(f"  training curves: {out / 'training_curves.png'}")
        put("report.json").write_text(json.dumps(report, indent=2))
        pending.commit()
    report["text"] = "\n".join(lines)
    return report


def record_card(report: dict, card_path: Path) -> dict:
    """Write the report's validation and test figures (per dataset: sun statistics, sun by elevation band,
    decomposition errors) into the card ``card_path`` (a run's model.json, written by training)."""
    card_path = Path(card_path)
    if not card_path.is_file():
        raise InputError(f"--record-card: no card {card_path} (train the run to its end first)")
    card = json.loads(card_path.read_text())
    for split in ("validation", "test"):
        block = {key.split("/")[0]: {"triplets": r["triplets"], "sun": r["sun"], "sun_by_elevation": r["sun_by_elevation"],
                                     **{k: r[k] for k in ("albedo_si_mse", "shading_si_mse", "albedo_lmse", "shading_lmse")}}
                 for key, r in report.items() if isinstance(r, dict) and key.endswith("/" + split)}
        if block:
            card[split] = block
    tmp = card_path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(card, indent=2))
    tmp.replace(card_path)
    return card


OUTPUT_SUFFIXES = ("_albedo.exr", "_shading.exr", "_albedo.png", "_shading.png")
MIN_SIDE = 32  # pixels on the short side: below it an image holds too little to decompose


def decompose_outputs(images, out_dir) -> list[tuple[Path, str]]:
    """Every file ``sunlit decompose`` writes, as ``(path, what)`` pairs: four per image and decompose.json."""
    out = Path(out_dir)
    files = [(out / f"{Path(img).stem}{suffix}", f"--out ({Path(img).name})")
             for img in images for suffix in OUTPUT_SUFFIXES]
    return files + [(out / "decompose.json", "--out")]


def _read_input(path: Path, model):
    """The network input of one image, refused in words when it is too small or one flat colour."""
    from estimator.exr import read_exr

    from .infer import read_photo

    if path.suffix.lower() == ".exr":
        img, linear = read_exr(path)[..., :3], True
        if img.shape[-1] == 1:
            img = np.repeat(img, 3, axis=-1)
    else:
        img, linear = read_photo(path, model.input_size), False
    h, w = img.shape[:2]
    if min(h, w) < MIN_SIDE:
        raise InputError(f"{path}: {w}x{h} pixels is too small to decompose (at least {MIN_SIDE} on the short side)")
    if not np.isfinite(img).all():
        raise InputError(f"{path}: holds NaN or infinite pixels")
    if linear and float(img.max()) <= 0.0:
        raise InputError(f"{path}: no pixel is brighter than black (radiance is not negative); it has no shading "
                         "to read a sun from")
    if float(np.ptp(np.maximum(img, 0.0).reshape(-1, 3), axis=0).max()) <= (1e-6 if linear else 1.0 / 255):
        raise InputError(f"{path}: the image is one flat colour; it has no shading to read a sun from")
    return model.prepare(img, linear=linear)


def decompose(images, checkpoint, out_dir) -> list[dict]:
    """Albedo and shading images plus the sun estimate (camera frame) for any sRGB or EXR image, with the
    shipped model (``checkpoint`` None), an exported ``model.onnx`` or a ``.pt`` checkpoint.

    Before any work, no output may land on an input or on another output (two images with one name); the
    files are staged and moved into place together at the end, so a failure on any image leaves none."""
    from PIL import Image

    from estimator.exr import write_exr
    from estimator.outputs import check_distinct

    from .infer import load

    paths = [Path(p) for p in images]
    for path in paths:
        if path.is_dir():
            raise InputError(f"{path}: is a folder; give image files")
        if not path.is_file():
            raise InputError(f"{path}: no such image")
    by_stem: dict = {}
    for i, path in enumerate(paths):
        if any(os.path.realpath(path) == os.path.realpath(q) for q in paths[:i]):
            raise InputError(f"{path}: is listed twice; give each image once")
        other = by_stem.setdefault(path.stem, path)
        if other != path:
            raise InputError(f"{other} and {path} would both write {path.stem}_albedo and {path.stem}_shading in "
                             f"--out {out_dir}; rename one of them (or decompose them into two folders)")
    inputs = [(p, "image") for p in paths]
    if checkpoint:
        inputs += [(Path(checkpoint), "--checkpoint"), (Path(checkpoint).with_suffix(".json"), "--checkpoint card")]
    check_distinct(decompose_outputs(paths, out_dir), inputs)
    model = load(checkpoint)
    out = Path(out_dir)
    results = []
    with PendingOutputs() as pending:
        for path in paths:
            x = _read_input(path, model)
            A, S, v = model.predict(x[None])
            stem = out / path.stem
            write_exr(pending.stage(f"{stem}_albedo.exr", "--out"), A[0].transpose(1, 2, 0))
            write_exr(pending.stage(f"{stem}_shading.exr", "--out"), S[0].transpose(1, 2, 0))
            Image.fromarray(_to_u8(A[0])).save(pending.stage(f"{stem}_albedo.png", "--out"), format="PNG")
            Image.fromarray(_to_u8(S[0], 0.5)).save(pending.stage(f"{stem}_shading.png", "--out"), format="PNG")
            sun = v[0] / max(float(np.linalg.norm(v[0])), 1e-9)
            results.append({"image": str(path), "sun_camera": [float(s) for s in sun], "model": model.source})
        pending.stage(out / "decompose.json", "--out").write_text(json.dumps(results, indent=2))
        pending.commit()
    return results
