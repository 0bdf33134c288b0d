"""Where a network's error comes from, by true elevation band: the answered elevation, how far the azimuth is
off and the angular error (medians over sequences), for the four-stage or e2e network alone on rendered
footage. The four-stage network's "sun overhead" answers show here as a high answered elevation with a small
azimuth error (docs/results.md).

    python benchmarks/elevation_bias.py data/val-seq --method four-stage [--model path.onnx] [--out DIR]

Run it on validation footage only: it is a diagnosis, and a diagnosis on the test split is a look at it.
"""

import argparse
import json
from functools import partial
from pathlib import Path

import numpy as np
from common import timeit  # noqa: F401  (puts the repository on sys.path, sets the thread counts)

from estimator.core.defaults import CROPS_PER_FRAME, WORK_WIDTH
from estimator.core.geometry import angular_error_deg, elevation_azimuth
from estimator.evaluate import find_sequences, load_eval_sequence

BANDS = ((0.0, 15.0, "below 15 deg"), (15.0, 35.0, "15 to 35 deg"), (35.0, 91.0, "35 deg and up"))


def estimate(method: str, model_path, seqs, seed: int):
    """(true elevation, answered elevation, signed azimuth difference, angular error) per sequence."""
    from tqdm import tqdm

    if method == "four-stage":
        from estimator.core.four_stage import estimate_sequence
        from estimator.core.inference import load_model

        model, width = load_model(model_path), WORK_WIDTH
        run = partial(estimate_sequence, model=model, crops_per_frame=CROPS_PER_FRAME, seed=seed)
    else:
        from estimator.core.e2e import estimate_sequence_e2e, load_e2e_model

        model = load_e2e_model(model_path)
        width = model.work_width
        run = partial(estimate_sequence_e2e, model=model, seed=seed)
    rows = []
    for s in tqdm(seqs, desc=method, unit="seq"):
        fo, truth = load_eval_sequence(s, seed, width)[:2]
        v = run(fo).sun_world
        (et, at), (ep, ap) = elevation_azimuth(truth), elevation_azimuth(v)
        d_az = float((ap - at + 180.0) % 360.0 - 180.0)
        rows.append((float(et), float(ep), d_az, float(angular_error_deg(v, truth))))
    return np.array(rows), getattr(model, "name", "")


def table(a: np.ndarray) -> list[dict]:
    out = []
    for lo, hi, name in BANDS:
        k = (a[:, 0] >= lo) & (a[:, 0] < hi)
        if k.any():
            out.append({"band": name, "n": int(k.sum()), "answered_elevation_deg": float(np.median(a[k, 1])),
                        "azimuth_off_deg": float(np.median(np.abs(a[k, 2]))),
                        "error_deg": float(np.median(a[k, 3]))})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data", nargs="+")
    ap.add_argument("--method", choices=["four-stage", "e2e"], default="four-stage")
    ap.add_argument("--model", default=None, help="network file (default: the shipped one)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None, help="folder for report.json")
    a = ap.parse_args()
    seqs = find_sequences(a.data)
    rows, name = estimate(a.method, a.model, seqs, a.seed)
    t = table(rows)
    print(f"{a.method} ({name}), {len(seqs)} sequences")
    print("| true elevation | sequences | answered elevation (median) | azimuth off by (median) | error (median) |")
    print("|---|---|---|---|---|")
    for r in t:
        print(f"| {r['band']} | {r['n']} | {r['answered_elevation_deg']:.1f} deg | {r['azimuth_off_deg']:.1f} deg "
              f"| {r['error_deg']:.1f} deg |")
    if a.out:
        Path(a.out).mkdir(parents=True, exist_ok=True)
        report = {"method": a.method, "model": name, "data": a.data, "bands": t,
                  "sequences": [dict(zip(("true_elevation_deg", "answered_elevation_deg", "azimuth_diff_deg",
                                          "error_deg"), r)) for r in rows.tolist()]}
        (Path(a.out) / "report.json").write_text(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
