"""Poses from the footage itself on rendered sequences (validation only): the rotation error of the estimated
poses against the true ones, and how far the default estimate without poses lands from the same frames'
estimate with their true poses (and from the true sun).

    .venv/bin/sunlit render estimator/recipes/pan-sequences.yaml --out data/pan-seq --count 16 --seed 90000
    .venv/bin/python benchmarks/registration.py --data data/pan-seq
"""

import argparse
import json
from pathlib import Path

import common  # noqa: F401  (repository root on the path, single-threaded BLAS)
import numpy as np

from estimator.core.geometry import rotation_angle_deg


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", nargs="+", required=True, help="datagen sequence datasets")
    ap.add_argument("--method", default="auto", help="estimator (default: the default, auto)")
    ap.add_argument("--json", help="write the per-sequence figures here")
    args = ap.parse_args()

    from estimator.checkpoints import load_e2e_model, load_model
    from estimator.core.fusion import plan_method, run_estimate
    from estimator.core.geometry import angular_error_deg
    from estimator.core.four_stage import in_world_frame
    from estimator.dataset import sequences as list_sequences
    from estimator.footage import load_footage

    network, fused = plan_method(args.method)
    model = load_e2e_model(None) if network == "e2e" else load_model(None)
    rows = []
    for seq in [s for d in args.data for s in list_sequences(Path(d))]:
        P = json.loads((seq / "poses.json").read_text())
        truth = np.asarray(P["sun_world"])
        Rs = [np.asarray(f["R_world_from_camera"]) for f in P["frames"]]
        given = load_footage(seq, seq / "poses.json", warn=lambda m: None)
        posed = run_estimate(given, network, model, fused).sun_world
        flat = [seq / f["image"] for f in P["frames"]]
        row = {"sequence": seq.name, "sun_in_view": bool(P.get("sun_in_view")), "path": P.get("path")}
        try:
            un = _unposed(flat, P["hfov_deg"], load_footage)
        except Exception as exc:  # refused: counted, with the reason
            row["refused"] = str(exc)
            rows.append(row)
            print(f"{seq.name}: refused: {exc}")
            continue
        if un.R_level_from_world is None:
            row["found_static"] = True
            rows.append(row)
            print(f"{seq.name}: taken as static")
            continue
        est = [un.R_level_from_world.T @ R for R in un.poses]  # back to the first camera's frame
        steps = [rotation_angle_deg((Rs[i - 1].T @ Rs[i]).T @ (est[i - 1].T @ est[i]))
                 for i in range(1, len(Rs))]
        ends = rotation_angle_deg((Rs[0].T @ Rs[-1]).T @ (est[0].T @ est[-1]))
        up_true = Rs[0].T @ np.array([0.0, 0.0, 1.0])  # the true vertical in the first camera's frame
        up_est = un.R_level_from_world.T @ np.array([0.0, 0.0, 1.0])
        res = in_world_frame(run_estimate(un, network, model, fused), Rs[0] @ un.R_level_from_world.T)
        row.update(step_err_deg=steps, end_err_deg=ends, level_err_deg=float(angular_error_deg(up_true, up_est)),
                   unposed_vs_posed_deg=float(angular_error_deg(res.sun_world, posed)),
                   posed_err_deg=float(angular_error_deg(posed, truth)),
                   unposed_err_deg=float(angular_error_deg(res.sun_world, truth)))
        rows.append(row)
        print(f"{seq.name}: steps {np.median(steps):.2f} (max {max(steps):.2f}) deg, end to end {ends:.2f} deg, "
              f"level {row['level_err_deg']:.1f} deg; unposed vs posed {row['unposed_vs_posed_deg']:.1f} deg; "
              f"error posed {row['posed_err_deg']:.1f}, unposed {row['unposed_err_deg']:.1f} deg"
              f"{' (sun in view)' if row['sun_in_view'] else ''}")
    ok = [r for r in rows if "step_err_deg" in r]
    if ok:
        steps = np.concatenate([r["step_err_deg"] for r in ok])
        print(f"\n{len(ok)} of {len(rows)} sequences registered ({sum('refused' in r for r in rows)} refused, "
              f"{sum('found_static' in r for r in rows)} taken as static)")
        print(f"rotation error per step: median {np.median(steps):.2f}, 90th percentile "
              f"{np.percentile(steps, 90):.2f} deg; end to end median {np.median([r['end_err_deg'] for r in ok]):.2f} deg")
        print(f"vertical (average camera taken as level) off by median {np.median([r['level_err_deg'] for r in ok]):.1f} deg")
        for key, what in (("unposed_vs_posed_deg", "unposed answer from the posed one"),
                          ("posed_err_deg", "error with true poses"), ("unposed_err_deg", "error without poses")):
            v = [r[key] for r in ok]
            print(f"{what}: median {np.median(v):.1f}, mean {np.mean(v):.1f} deg")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))


def _unposed(files, hfov, load_footage):
    """The sequence's frames as a user's folder without poses (copied flat into a temporary folder)."""
    import shutil
    import tempfile

    d = Path(tempfile.mkdtemp(prefix="sunlit-unposed-"))
    for k, f in enumerate(files):
        shutil.copy(f, d / f"frame_{k:03d}{f.suffix}")
    try:
        return load_footage(d, None, hfov, warn=lambda m: None)
    finally:
        shutil.rmtree(d, ignore_errors=True)


if __name__ == "__main__":
    main()
