"""How well the cast-shadows cue (:mod:`estimator.core.cast_shadows`) reads the axis of the sun's azimuth, per
scene family: each panorama is cut into a pan, a locked-off plate and eight random views (as
``sunlit eval estimator --paths pan,static,random`` cuts them), and the cue's axis is compared with the true
azimuth (0 to 90 deg; a uniform guess scores 45 deg median).

    python benchmarks/cast_shadows.py data/val-pano data/train-pano-5000 [--count 80] [--out report.txt]

Its thresholds were chosen on the park family of the validation footage; the other families are the training
mix's, which the cue never saw (it learns nothing), so they say how far its design carries.
"""

import argparse
import json
import sys

import common  # repository on the path, single-threaded BLAS
import numpy as np


def family_errors(data_dirs, count: int) -> dict:
    from tqdm import tqdm

    from estimator.core.cast_shadows import axial_error_deg, cast_shadow_cue
    from estimator.core.defaults import WORK_WIDTH
    from estimator.core.fusion import cue_poses
    from estimator.evaluate import find_sequences, load_eval_sequence

    seqs = [s for d in data_dirs for s in find_sequences([d])[:count] if s.name.startswith("pano_")]
    out: dict = {}
    for s in tqdm(seqs, desc="cast shadows", unit="panorama"):
        kind = json.loads((s / "meta.json").read_text())["scene"]["kind"]
        for path in ("pan", "static", "random"):
            ev = load_eval_sequence(s, 0, WORK_WIDTH, path)
            poses, R_f = cue_poses(ev.footage)
            c = cast_shadow_cue(ev.footage.frames, poses, ev.footage.hfovs)
            truth = R_f @ np.asarray(ev.truth)
            e = axial_error_deg(c.detail["axis_azimuth_deg"], truth) if c.fired else np.nan
            out.setdefault(kind, []).append((path, float(ev.elevation_deg), e))
    return out


def report_lines(out: dict) -> list[str]:
    lines = ["family        pieces  fired  axis error median  within 15 deg  (sun below 35 deg: median, n)"]
    for kind, v in sorted(out.items()):
        e = np.array([x[2] for x in v])
        el = np.array([x[1] for x in v])
        f = ~np.isnan(e)
        low = f & (el < 35)
        med = np.median(e[f]) if f.any() else float("nan")
        lines.append(f"{kind:<13} {len(v):>6} {f.sum():>6} {med:>18.1f} "
                     f"{100 * np.mean(e[f] <= 15) if f.any() else 0:>13.0f} %  "
                     f"({np.median(e[low]) if low.any() else float('nan'):.1f}, {low.sum()})")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data", nargs="+", help="panorama folders")
    ap.add_argument("--count", type=int, default=80, help="panoramas per folder (default 80)")
    ap.add_argument("--out", help="also write the report here")
    a = ap.parse_args(argv)
    return common.emit(report_lines(family_errors(a.data, a.count)), a.out)


if __name__ == "__main__":
    sys.exit(main())
