"""Section 3.5 of the reference, measured: the compact intrinsic recipe with one switch changed at a time,
each trained for the same budget with the honest split (validation picks best.pt, the test split is
reported), then evaluated per dataset with the sun head by elevation band. Prints a table and writes it to
``--out``/ablations.md (and ablations.json) for docs/results.md.

    python benchmarks/intrinsic_ablations.py --data data/tri-prim data/tri-real --minutes 10 [--device auto]

Variants: the U-Net (baseline), the autoencoder without skips, direct supervision on (``w_supervised`` 1),
sRGB instead of linear inputs. The thesis expects the U-Net to beat the autoencoder, direct supervision to
help the decomposition, and linear inputs to help the sun head.
"""

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import ablation_runs  # noqa: E402  (also: repository root on the path, single-threaded OpenBLAS)

from intrinsic.evaluate import evaluate  # noqa: E402
from intrinsic.train import load_config, train  # noqa: E402

VARIANTS = {
    "U-Net, linear, Eq. 3.1 + 3.2 (baseline)": {},
    "autoencoder (no skips)": {"model": "compact-autoencoder"},
    "direct supervision on (w_supervised 1)": {"w_supervised": 1.0},
    "sRGB inputs": {"input": "srgb"},
}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", nargs="+", required=True)
    ap.add_argument("--recipe", default="intrinsic/recipes/train-compact.yaml")
    ap.add_argument("--minutes", type=float, default=10.0, help="training budget per variant (default 10)")
    ap.add_argument("--device", default="auto", choices=["auto", "cpu", "cuda"])
    ap.add_argument("--out", default="runs/intrinsic-ablations")
    ap.add_argument("--only", nargs="*", help="variant names (substrings) to run")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = load_config(args.recipe)
    rows = []
    for name, change, run in ablation_runs(VARIANTS, args.only, out):
        slug = run.name
        cfg = replace(base, **change, max_minutes=args.minutes, device=args.device)
        if not (run / "summary.json").is_file():
            train(cfg, args.data, run, resume=(run / "last.pt").is_file(), progress=False,
                  log=lambda m, s=slug: print(f"  [{s}] {m}", file=sys.stderr))
        rep = evaluate(run / "best.pt", args.data, run / "eval")
        summary = json.loads((run / "summary.json").read_text())
        for key, r in rep.items():
            if not isinstance(r, dict) or not key.endswith("/test"):
                continue
            val = rep.get(key.replace("/test", "/validation"), {})
            rows.append({"variant": name, "dataset": key.split("/")[0], "sun_median": r["sun"]["median"],
                         "val_sun_median": val.get("sun", {}).get("median"), "triplets": r["triplets"],
                         "sun_by_elevation": r["sun_by_elevation"], "albedo_si_mse": r["albedo_si_mse"],
                         "shading_si_mse": r["shading_si_mse"], "albedo_lmse": r["albedo_lmse"],
                         "shading_lmse": r["shading_lmse"], "epochs": summary["epochs"],
                         "device": summary.get("device", "cpu")})
    lines = [f"Section 3.5 ablations, test split, {args.minutes:g} min of training each (the validation split's "
             "sun median, which picked each variant's best epoch, in brackets)", "",
             "| variant | dataset | test triplets | sun median | el < 15 | 15-35 | >= 35 | albedo si-MSE | "
             "shading si-MSE | albedo LMSE | shading LMSE | epochs |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        b = r["sun_by_elevation"]
        cell = lambda k: f"{b[k]['median']:.1f}" if b[k]["median"] is not None else "-"  # noqa: E731
        vm = f" ({r['val_sun_median']:.1f})" if r["val_sun_median"] is not None else ""
        lines.append(f"| {r['variant']} | {r['dataset']} | {r['triplets']} | {r['sun_median']:.1f}{vm} | {cell('el < 15')} | "
                     f"{cell('15 <= el < 35')} | {cell('el >= 35')} | {r['albedo_si_mse']:.4f} | "
                     f"{r['shading_si_mse']:.4f} | {r['albedo_lmse']:.4f} | {r['shading_lmse']:.4f} | {r['epochs']} |")
    text = "\n".join(lines)
    print(text)
    (out / "ablations.md").write_text(text + "\n")
    (out / "ablations.json").write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
