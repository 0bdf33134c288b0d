"""The fusion's calibration cross-validated on validation footage: does a change to the cues or the
calibration help on footage that did not calibrate it? The pieces (the panoramas cut into pans, locked-off
plates and random views, and rendered walks) are split into folds by their source panorama or walk; each
fold is calibrated on the others (:func:`estimator.eval_fused.fit_calibration`) and scored once. Prints the
median / mean error by camera kind, each cue's error where it fired, the confidence's Brier score, its mean
against the share of answers within 15 deg, and how the answers given with confidence >= 0.8 fared, for
each variant:

- ``sky cues only``: the visible sun, the glare, the sky;
- ``with cast_shadows``: those and the cast shadows on the ground (:mod:`estimator.core.cast_shadows`, its
  edges picked by the shipped edge classifier), as the shipped card fuses them, its confidence's map fitted
  in sample on the training folds as ``sunlit eval estimator --calibrate`` fits it, or cross-fitted (on
  answers fused with cue widths from other folds: ``fit_calibration``'s ``cross_fit``);
- ``shipped card``: the fusion card in ``estimator/assets`` as it is, refitted on nothing (on pieces its
  validation saw, an in-sample figure).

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

ALL_CUES = ("visible_sun", "glare", "sky", "cast_shadows")
# (cues fused, folds the confidence's map is cross-fitted over inside each training fold; 0: fitted in sample)
VARIANTS = {"sky cues only": (("visible_sun", "glare", "sky"), 0),
            "with cast_shadows (shipped)": (ALL_CUES, 0),
            "with cast_shadows, map cross-fitted": (ALL_CUES, 4)}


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
        rows.append(_one(s, fs, e2, seed, p))
    return rows


def shipped_card(rows: list) -> dict:
    """The shipped fusion card's errors and confidences on every piece, refitted on nothing."""
    from estimator.core.inference import fusion_card
    from estimator.eval_fused import _fused_errors

    card = dict(fusion_card())
    net = card.get("network", "e2e")  # as the evaluation fuses it (estimator.eval_fused._fused_block)
    sigma = float((card.get("network_sigma_deg") or {}).get(net, 40.0))
    _, e, c = _fused_errors(rows, net, sigma, float(card.get("sky_temperature", 1.0)), card)
    return {"err": e, "conf": c, "cues": {}}


def scene_rows(data_dirs, paths=("pan", "static", "random"), seed: int = 0, progress: bool = True) -> list:
    from tqdm import tqdm

    from estimator.eval_fused import _scene_cue_one, eval_jobs
    from estimator.evaluate import find_sequences

    jobs = eval_jobs(find_sequences(data_dirs), paths)
    return [_scene_cue_one(s, seed, p) for s, p in tqdm(jobs, desc="scene cues", unit="piece", disable=not progress)]


def cross_validate(rows: list, cues, folds: int = 2, scene: list = (), cross_fit: int = 0) -> dict:
    """Errors, confidences and cue errors of the default fusion (e2e) on every piece, each scored by a
    calibration fitted on the folds that do not hold its source
    (:func:`estimator.eval_fused.cross_validated_fusion`)."""
    from estimator.eval_fused import cross_validated_fusion, cue_error_deg

    rows = [{**r, "cues": [c for c in r["cues"] if c.name in cues]} for r in rows]
    err, conf = cross_validated_fusion(rows, cues, folds, scene, cross_fit)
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
                     f"e2e {np.median(net[m]):5.1f}  Brier {cf['brier']:.3f}  "
                     f"stated {100 * np.mean(c):3.0f} % achieved {100 * np.mean(e <= 15):3.0f} %  {sure}")
    if res["cues"]:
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
    for name, (cues, cross_fit) in VARIANTS.items():
        lines += report_lines(rows, name, cross_validate(rows, cues, a.folds, scene, cross_fit))
    lines += report_lines(rows, "shipped card", shipped_card(rows))
    return common.emit(lines, a.out)


if __name__ == "__main__":
    sys.exit(main())
