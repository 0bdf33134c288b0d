"""The tables of docs/results.md, made from the committed reports so that the page never carries a figure
by hand: each row is a method of a ``sunlit eval estimator --method fused`` report (report.json), with
the sequence median / mean in degrees and the share within 15 and 30 deg, overall and by group.

    python benchmarks/results_tables.py "old models=docs/eval/fused-test-models-v1/report.json:four-stage,e2e" \\
        "new models=docs/eval/fused-test/report.json:four-stage,e2e,fused (e2e)"

Each argument is LABEL=REPORT[:METHOD,METHOD...] (all methods when none are named).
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


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("specs", nargs="+", help="LABEL=REPORT[:METHOD,...]")
    ap.add_argument("--groups", nargs="*", default=GROUPS)
    a = ap.parse_args()
    table = [r for s in a.specs for r in rows(s)]
    print("Sequence error: median / mean (deg), % within 15 / 30 deg; n per group in the header.\n")
    first = table[0][2]
    print("| | method | " + " | ".join(f"{g} (n={first.get(g, {}).get('n', 0)})" for g in a.groups) + " |")
    print("|---|---|" + "---|" * len(a.groups))
    for label, m, by in table:
        print(f"| {label} | {m} | " + " | ".join(cell(by.get(g)) for g in a.groups) + " |")


if __name__ == "__main__":
    main()
