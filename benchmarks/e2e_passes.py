"""The e2e estimate with more forward passes over fresh crop draws, each with and without the mirrored view
(``estimate_sequence_e2e(mirror=...)``), on the validation footage only: median, mean and % within 15 / 30 deg
of the e2e network alone for each setting, and the time per sequence.

    python benchmarks/e2e_passes.py data/val-seq --passes 1 4 8 16 --out docs/eval/e2e-passes-validation
    python benchmarks/e2e_passes.py data/val-pano data/val-village --paths pan,static,random --passes 1 4

The choice it supports (fixed before it was run, 2026-12-17): the number of passes with the lowest
0.5 * (median + mean) on validation, ties to fewer passes; it then ships only if the fused validation
estimate with it is within 0.5 deg of the one-pass fused median.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
from common import timeit  # noqa: F401  (puts the repository on sys.path, sets the thread counts)

from estimator.core.e2e import estimate_sequence_e2e, load_e2e_model
from estimator.core.geometry import angular_error_deg
from estimator.eval_fused import eval_jobs
from estimator.evaluate import find_sequences, load_eval_sequence


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data", nargs="+")
    ap.add_argument("--passes", type=int, nargs="+", default=[1, 4, 8, 16])
    ap.add_argument("--model", default=None, help="e2e model (default: the shipped one)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--paths", default=None, help="footage kinds cut from each panorama (pan,static,random); "
                    "default: the panorama as the evaluation reads it")
    ap.add_argument("--mirror", choices=("both", "on", "off"), default="both",
                    help="with the mirrored view, without it, or both (default)")
    ap.add_argument("--out", default=None, help="folder for report.json")
    a = ap.parse_args()
    model = load_e2e_model(a.model)
    seqs = find_sequences(a.data)
    jobs = eval_jobs(seqs, a.paths.split(",")) if a.paths else [(s, None) for s in seqs]
    footage = [load_eval_sequence(s, a.seed, model.work_width, p)[:2] for s, p in jobs]
    mirrors = {"both": (False, True), "on": (True,), "off": (False,)}[a.mirror]
    report = {"model": model.name, "n": len(footage), "split": "validation", "data": list(a.data),
              "paths": a.paths, "eval_seed": a.seed, "passes": {}}
    for k, mirror in ((k, m) for k in a.passes for m in mirrors):
        t0 = time.perf_counter()
        err = np.array([float(angular_error_deg(
            estimate_sequence_e2e(fo, model, a.seed, passes=k, mirror=mirror).sun_world, t)) for fo, t in footage])
        ms = 1000 * (time.perf_counter() - t0) / len(footage)
        row = {"median": float(np.median(err)), "mean": float(np.mean(err)), "within_15": float(np.mean(err <= 15) * 100),
               "within_30": float(np.mean(err <= 30) * 100), "ms_per_sequence": ms}
        row["score"] = 0.5 * (row["median"] + row["mean"])
        key = f"{k}+mirror" if mirror else str(k)
        report["passes"][key] = row
        print(f"passes {key:>9}: e2e alone {row['median']:.1f} / {row['mean']:.1f} deg, {row['within_15']:.0f} / "
              f"{row['within_30']:.0f} % within 15 / 30, {ms:.0f} ms a sequence (validation, n={len(footage)})")
    best = min(report["passes"].items(), key=lambda kv: (round(kv[1]["score"], 6), int(kv[0].split("+")[0])))
    report["chosen"] = best[0]
    print(f"chosen by 0.5 * (median + mean), ties to fewer passes: {best[0]}")
    if a.out:
        Path(a.out).mkdir(parents=True, exist_ok=True)
        (Path(a.out) / "report.json").write_text(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
