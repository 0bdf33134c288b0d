"""The tables of docs/results.md, made from the committed reports so that the page never carries a figure
by hand: each row is a method of a ``sunlit eval estimator --method fused`` report (report.json), with
the sequence median / mean in degrees and the share within 15 and 30 deg, overall and by group.

    python benchmarks/results_tables.py \\
        "shipped=docs/eval/fused-test-models-v2-decoupled/report.json:four-stage,e2e,fused (e2e),naive rule"

Each argument is LABEL=REPORT[:METHOD,METHOD...] (all methods when none are named). ``--intrinsic
REPORT`` instead prints Table 3.1's analogue from a ``sunlit eval intrinsic`` report, one row per dataset
and split, test first:

    python benchmarks/results_tables.py --intrinsic docs/eval/intrinsic/report.json

``--calibration REPORT`` prints the default's confidence calibration per camera kind (Brier score, hit rate
against mean stated confidence, the answers given with confidence >= 0.8 and how many of them were within
15 deg). ``--bootstrap REPORT`` prints the default's median error per camera kind with a 95 % bootstrap
interval over the report's pieces (how far a split of that size can move it), and the confidence's Brier
score with its interval.
"""

import argparse
import json
from pathlib import Path

GROUPS = ["all", "el < 15", "15 <= el < 35", "el >= 35", "moving camera", "static camera", "sun in view",
          "sun not in view"]


def rows(spec: str):
    label, rest = spec.split("=", 1)
    path, _, methods = rest.partition(":")
    rep = json.loads(Path(path).read_text())
    names = [m for m in methods.split(",") if m] or list(rep["by_group"])
    return [(label, m, rep["by_group"][m]) for m in names]


def cell(g: dict | None) -> str:
    if not g or not g.get("n"):
        return "-"
    return f"{g['median']:.1f} / {g['mean']:.1f}, {g['within_15']:.0f} / {g['within_30']:.0f}"


def intrinsic_table(path: str) -> str:
    rep = json.loads(Path(path).read_text())
    order = {"test": 0, "validation": 1, "train": 2}
    keys = sorted((k for k, v in rep.items() if isinstance(v, dict) and "sun" in v),
                  key=lambda k: (order.get(k.split("/")[1], 3), k))
    bands = ["el < 15", "15 <= el < 35", "el >= 35"]
    out = ["| dataset / split | triplets | median | mean | min | max | mean-sun baseline median | "
           + " | ".join(f"median, {b}" for b in bands) + " | albedo si-MSE | albedo LMSE | shading si-MSE |",
           "|---|---|---|---|---|---|---|" + "---|" * (len(bands) + 3)]
    for k in keys:
        r, s = rep[k], rep[k]["sun"]
        by = r["sun_by_elevation"]
        band = [f"{by[b]['median']:.1f} ({by[b]['n']})" if by[b]["n"] else "-" for b in bands]
        out.append(f"| {k} | {r['triplets']} | {s['median']:.2f} | {s['mean']:.2f} | {s['min']:.2f} | {s['max']:.2f} | "
                   f"{r['sun_mean_baseline']['median']:.2f} | " + " | ".join(band)
                   + f" | {r['albedo_si_mse']:.4f} | {r['albedo_lmse']:.4f} | {r['shading_si_mse']:.2f} |")
    return "\n".join(out)


def calibration_table(path: str) -> str:
    rep = json.loads(Path(path).read_text())
    out = ["| camera kind | n | Brier score | within 15 deg | mean confidence | confidence >= 0.8 | of those within 15 deg |",
           "|---|---|---|---|---|---|---|"]
    for k, c in rep["confidence_calibration"].items():
        if c.get("n"):
            sure = f"{100 * c['sure_within']:.0f} %" if c["sure_n"] else "-"
            out.append(f"| {k} | {c['n']} | {c['brier']:.3f} | {100 * c['hit_rate']:.0f} % | "
                       f"{100 * c['mean_confidence']:.0f} % | {c['sure_n']} | {sure} |")
    return "\n".join(out)


def bootstrap_table(path: str, method: str = "fused (e2e)", reps: int = 4000, seed: int = 0) -> str:
    import numpy as np

    rows_ = json.loads(Path(path).read_text())["sequences"]
    rng = np.random.default_rng(seed)
    groups = [("all", lambda r: True)] + [(k, lambda r, k=k: r["path"] == k)
                                         for k in dict.fromkeys(r["path"] for r in rows_)]
    groups.insert(2, ("pan, sun not in view", lambda r: r["path"] == "pan" and not r["sun_in_view"]))
    out = [f"| {method}: camera kind | n | median (deg) | 95 % bootstrap interval | Brier score | 95 % interval |",
           "|---|---|---|---|---|---|"]
    for name, sel in groups:
        e = np.array([r[f"{method}_deg"] for r in rows_ if sel(r)])
        c = np.array([r["confidence"] for r in rows_ if sel(r)])
        if e.size:
            idx = rng.integers(0, e.size, (reps, e.size))
            b = np.median(e[idx], axis=1)
            sq = (c - (e <= 15)) ** 2
            bb = sq[idx].mean(axis=1)
            out.append(f"| {name} | {e.size} | {np.median(e):.1f} | {np.percentile(b, 2.5):.1f} - "
                       f"{np.percentile(b, 97.5):.1f} | {sq.mean():.3f} | {np.percentile(bb, 2.5):.3f} - "
                       f"{np.percentile(bb, 97.5):.3f} |")
    return "\n".join(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("specs", nargs="*", help="LABEL=REPORT[:METHOD,...]")
    ap.add_argument("--groups", nargs="*", default=GROUPS)
    ap.add_argument("--intrinsic", metavar="REPORT", help="Table 3.1's analogue from a sunlit eval intrinsic report")
    ap.add_argument("--calibration", metavar="REPORT", help="the confidence's calibration per camera kind")
    ap.add_argument("--bootstrap", metavar="REPORT", help="the default's median and Brier score per camera kind, 95 %% intervals")
    a = ap.parse_args()
    if a.bootstrap:
        print(bootstrap_table(a.bootstrap))
        return
    if a.calibration:
        print(calibration_table(a.calibration))
        return
    if a.intrinsic:
        print(intrinsic_table(a.intrinsic))
        return
    if not a.specs:
        ap.error("give LABEL=REPORT specs or --intrinsic REPORT")
    table = [r for s in a.specs for r in rows(s)]
    print("Sequence error: median / mean (deg), % within 15 / 30 deg; n per group in the header.\n")
    first = table[0][2]
    print("| | method | " + " | ".join(f"{g} (n={first.get(g, {}).get('n', 0)})" for g in a.groups) + " |")
    print("|---|---|" + "---|" * len(a.groups))
    for label, m, by in table:
        print(f"| {label} | {m} | " + " | ".join(cell(by.get(g)) for g in a.groups) + " |")


if __name__ == "__main__":
    main()
