"""Ablations of the end-to-end model (Tables 4.5 to 4.7 analogues) at a fixed, short budget: loss terms,
positional encoding (cyclic, standard sinusoidal, none) and the number of frames and crops. Each variant is
the compact recipe with one switch changed, trained for the same number of steps (``--steps``, of 8
sequences each) from the same start, then evaluated on the validation panoramas (every val_every-th, cut into
sequences as for evaluation). Prints a table and writes it to ``--out``/ablations.md.

    python benchmarks/e2e_ablations.py --data data/train-pano-v2 --steps 120
"""

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import ablation_runs  # noqa: E402  (also: repository root on the path, single-threaded OpenBLAS)

from estimator.evaluate import evaluate_sequences  # noqa: E402
from estimator.train_e2e import load_train_config, train  # noqa: E402

VARIANTS = {
    "baseline (L_sun + L_param, cyclic, 8x4)": {},
    "loss: L_sun only": {"loss": "sun"},
    "posenc: standard sinusoidal": {"posenc": "sinusoidal"},
    "posenc: none": {"posenc": "none"},
    "4 frames x 4 crops": {"frames": 4},
    "16 frames x 2 crops": {"frames": 16, "crops_per_frame": 2},
    "8 frames x 8 crops": {"crops_per_frame": 8, "batch_size": 4},
}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", nargs="+", required=True)
    ap.add_argument("--recipe", default="estimator/recipes/train-e2e-compact-v2.yaml")
    ap.add_argument("--steps", type=int, default=120, help="training steps per variant (default 120)")
    ap.add_argument("--out", default="runs/e2e-ablations")
    ap.add_argument("--only", nargs="*", help="variant names (substrings) to run")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base = load_train_config(args.recipe)
    rows = []
    for name, change, run in ablation_runs(VARIANTS, args.only, out):
        slug = run.name
        cfg = replace(base, **change, max_minutes=0.0, epochs=max(1, args.steps // 20), steps_per_epoch=20,
                      patience=100)
        if not (run / "model.onnx").is_file():
            train(cfg, args.data, run, progress=False, log=lambda m: print(f"  [{slug}] {m}", file=sys.stderr))
        rep = evaluate_sequences(args.data, run / "model.onnx", run / "eval", seed=0, progress=False,
                                 panorama_every=base.val_every, method="e2e")
        st = rep["stats"]["e2e sequence"]
        rmse = rep["sky_rmse"].get("normalised", {})
        rows.append((name, st["median"], st["mean"], rep["token_std_deg"], sum(rmse.values()) / max(len(rmse), 1),
                     json.loads((run / "model.json").read_text())["sequences_seen"],
                     json.loads((run / "model.json").read_text())["train_seconds"] / 60))
        print(f"{name:42s} median {st['median']:6.2f}  mean {st['mean']:6.2f}  token std {rep['token_std_deg']:6.2f}",
              flush=True)
    lines = [f"End-to-end ablations, {args.steps} training steps each (compact recipe, one switch changed), "
             f"evaluated on {len(rep['sequences'])} held-back panorama sequences", "",
             "| variant | median deg | mean deg | token std deg | mean sky RMSE (normalised) | sequences seen | train min |",
             "|---|---|---|---|---|---|---|"]
    lines += [f"| {r[0]} | {r[1]:.2f} | {r[2]:.2f} | {r[3]:.2f} | {r[4]:.3f} | {r[5]} | {r[6]:.1f} |" for r in rows]
    text = "\n".join(lines)
    (out / "ablations.md").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
