"""The fusion's calibration cross-validated on validation footage: does a change to the cues or the
calibration help on footage that did not calibrate it? The pieces (the panoramas cut into pans, locked-off
plates and random views, and rendered walks) are split into folds by their source panorama or walk; each
fold is calibrated on the others (:func:`estimator.eval_fused.fit_calibration`) and scored once. Prints the
median / mean error by camera kind, each cue's error where it fired, the confidence's Brier score and how
the answers given with confidence >= 0.8 fared, for each variant:

- ``sky cues only``: the visible sun, the glare, the sky;
- ``with cast_shadows``: those and the cast shadows on the ground (:mod:`estimator.core.cast_shadows`, its
  edges picked by the shipped edge classifier), as the shipped card fuses them.

With ``--scene-cue-data`` (panoramas of other scene families), the cast shadows' width and outlier rate are
fitted on those pieces too, as ``sunlit eval estimator --method fused --calibrate --scene-cue-data`` fits them.

    python benchmarks/fusion_cv.py --data data/val-pano data/val-walks [--scene-cue-data DIR ...] [--folds 2]
                                   [--out report.txt]

It runs the networks and the cues once per piece (about 4 s each on two cores) and refits per fold and
variant. Validation only: it chooses designs, and its figures are labelled so.
"""

import argparse
import sys

import common  # repository on the path, single-threaded BLAS
import numpy as np

VARIANTS = {"sky cues only": ("visible_sun", "glare", "sky"),
            "with cast_shadows": ("visible_sun", "glare", "sky", "cast_shadows")}


def compute_rows(data_dirs, paths=("pan", "static", "random"), seed: int = 0, progress: bool = True) -> list:
    from tqdm import tqdm

    from estimator.core.e2e import load_e2e_model
    from estimator.core.inference import load_model
    from estimator.eval_fused import _one, eval_jobs
    from estimator.evaluate import find_sequences

    fs, e2 = load_model(None), load_e2e_model(None)
    jobs = eval_jobs(find_sequences(data_dirs), paths)
    rows = []
    for s, p in tqdm(jobs, desc="cues and networks", unit="piece", disable=not progress):
        r = _one(s, fs, e2, seed, p)
        r["source"] = f"{s.parent}/{s.name}"
        rows.append(r)
    return rows


def scene_rows(data_dirs, paths=("pan", "static", "random"), seed: int = 0, progress: bool = True) -> list:
    from tqdm import tqdm

    from estimator.eval_fused import _scene_cue_one, eval_jobs
    from estimator.evaluate import find_sequences

    jobs = eval_jobs(find_sequences(data_dirs), paths)
    return [_scene_cue_one(s, seed, p) for s, p in tqdm(jobs, desc="scene cues", unit="piece", disable=not progress)]


def cross_validate(rows: list, cues, folds: int = 2, scene: list = ()) -> dict:
    """Errors, confidences and cue errors of the default fusion (e2e) on every piece, each scored by a
    calibration fitted on the folds that do not hold its source."""
    from estimator.eval_fused import _fused_errors, cue_error_deg, fit_calibration

    rows = [{**r, "cues": [c for c in r["cues"] if c.name in cues]} for r in rows]
    sources = sorted({r["source"] for r in rows})
    fold_of = {s: i % folds for i, s in enumerate(sources)}
    err, conf = np.full(len(rows), np.nan), np.full(len(rows), np.nan)
    for k in range(folds):
        train = [r for r in rows if fold_of[r["source"]] != k]
        held = [i for i, r in enumerate(rows) if fold_of[r["source"]] == k]
        cal, _ = fit_calibration(train, cues=cues, scene_rows=scene)
        cal["network"] = "e2e"
        _, e, c = _fused_errors([rows[i] for i in held], "e2e", None, 1.0, cal)
        err[held], conf[held] = e, c
    cues = {}
    for r in rows:
        for c in r["cues"]:
            if c.fired:
                cues.setdefault(c.name, []).append(cue_error_deg(c, r))
    return {"err": err, "conf": conf, "cues": cues}


def report_lines(rows: list, name: str, res: dict) -> list[str]:
    from estimator.core.geometry import angular_error_deg
    from estimator.eval_fused import calibration_figures

    kinds = np.array([r["path"] for r in rows])
    net = np.array([float(angular_error_deg(r["nets"]["e2e"].sun_world, r["truth"])) for r in rows])
    lines = [f"variant {name}"]
    for k in ["all", *dict.fromkeys(kinds)]:
        m = np.ones(len(rows), bool) if k == "all" else kinds == k
        e, c = res["err"][m], res["conf"][m]
        cf = calibration_figures(e, c)
        sure = f"sure {cf['sure_n']} {cf['sure_within']:.2f}" if cf["sure_n"] else "sure 0"
        lines.append(f"  {k:<8} n {m.sum():>3}  fused {np.median(e):5.1f}/{np.mean(e):5.1f}  "
                     f"e2e {np.median(net[m]):5.1f}  Brier {cf['brier']:.3f}  {sure}")
    lines.append("  cues where fired (median deg; cast_shadows: its axis's azimuth error): " + ", ".join(
        f"{n} {np.median(v):.1f} ({len(v)})" for n, v in res["cues"].items()))
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", nargs="+", required=True,
                    help="validation folders (panoramas and/or sequences)")
    ap.add_argument("--scene-cue-data", nargs="+", default=(), help="panoramas of other scene families for the "
                    "scene cues' calibration")
    ap.add_argument("--folds", type=int, default=2, help="folds by source panorama or walk (default 2)")
    ap.add_argument("--out", help="also write the report here")
    a = ap.parse_args(argv)
    rows = compute_rows(a.data)
    scene = scene_rows(a.scene_cue_data) if a.scene_cue_data else []
    lines = [f"# Validation (development): the fusion's calibration {a.folds}-fold cross-validated by "
             f"source, {len(rows)} pieces of {', '.join(a.data)}"
             + (f"; the scene cues also on {len(scene)} pieces of {', '.join(a.scene_cue_data)}" if scene else "")
             + ". Median / mean deg."]
    for name, cues in VARIANTS.items():
        lines += report_lines(rows, name, cross_validate(rows, cues, a.folds, scene))
    return common.emit(lines, a.out)


if __name__ == "__main__":
    sys.exit(main())
