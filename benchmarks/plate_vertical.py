"""What the guessed vertical of a plate without poses costs: each panorama's locked-off plate (as
``sunlit eval estimator --paths static`` cuts it) is read through the pose the estimator assumes
(:func:`estimator.core.fusion.assumed_level_pose`: level, tilted the least that puts its sky above the horizon)
and through the camera's true pose, which the footage does not carry. Prints the guessed vertical's angle from
the true one, and the cast shadows' axis error (:mod:`estimator.core.cast_shadows`, the shipped edge classifier)
through each pose on the same frames.

    python benchmarks/plate_vertical.py data/val-pano [data/test-pano-98000 ...] [--out report.txt]

On the 96 plates of 71000+ and 98000+ (2026-12-22): the guess is 5.6 deg (median) from the true vertical, and
the axis is 25.2 deg off through it against 12.7 through the true pose. Validation only.
"""

import argparse
import sys

import common  # repository on the path, single-threaded BLAS
import numpy as np


def plate_rows(data_dirs, fused: bool = False) -> list[dict]:
    from tqdm import tqdm

    from estimator.core.cast_shadows import axial_error_deg, cast_shadow_cue
    from estimator.core.defaults import WORK_WIDTH
    from estimator.core.e2e import load_e2e_model
    from estimator.core.fusion import cue_poses, run_estimate
    from estimator.core.geometry import angular_error_deg
    from estimator.core.inference import shadow_edge_classifier
    from estimator.evaluate import find_sequences, load_eval_sequence
    from estimator.footage import Footage

    clf = shadow_edge_classifier()
    model = load_e2e_model(None) if fused else None
    rows = []
    for s in tqdm([s for s in find_sequences(data_dirs) if s.name.startswith("pano_")], desc="plates", unit="plate"):
        ev = load_eval_sequence(s, 0, WORK_WIDTH, "static")
        fo, P = ev.footage, ev.true_pose
        poses, R_f = cue_poses(fo)
        up_true, up_guess = P.T @ [0.0, 0.0, 1.0], poses[0].T @ [0.0, 0.0, 1.0]  # the world's up in the camera
        guessed = cast_shadow_cue(fo.frames, poses, fo.hfovs, clf)
        true = cast_shadow_cue(fo.frames, [P] * len(fo.frames), fo.hfovs, clf)
        sun_true_world = P @ ev.truth  # a plate's truth is in its camera's frame
        rows.append({
            "plate": f"{s.parent.name}/{s.name}",
            "vertical_deg": float(np.degrees(np.arccos(np.clip(up_true @ up_guess, -1, 1)))),
            "guessed": axial_error_deg(guessed.detail["axis_azimuth_deg"], R_f @ ev.truth) if guessed.fired else None,
            "true": axial_error_deg(true.detail["axis_azimuth_deg"], sun_true_world) if true.fired else None,
            "sun_in_view": ev.sun_in_view})
        if fused:  # the plate as it comes, and with its true pose given (a solved camera's: world = the true one)
            posed = Footage(fo.frames, fo.names, [P] * len(fo.frames), fo.hfovs, True)
            rows[-1]["fused_guessed"] = float(angular_error_deg(run_estimate(fo, "e2e", model, True).sun_world,
                                                                ev.truth))
            rows[-1]["fused_true"] = float(angular_error_deg(run_estimate(posed, "e2e", model, True).sun_world,
                                                             sun_true_world))
    return rows


def report_lines(rows: list[dict]) -> list[str]:
    v = np.array([r["vertical_deg"] for r in rows])
    lines = [(f"# Validation (development): {len(rows)} plates; the guessed vertical is {np.median(v):.1f} deg "
              f"(median; 90th percentile {np.percentile(v, 90):.1f}) from the true one")]
    for key, label in (("guessed", "through the guessed pose"), ("true", "through the true pose")):
        e = np.array([r[key] for r in rows if r[key] is not None])
        lines.append(f"  cast shadows {label:<25} fired on {len(e):3d}: axis {np.median(e):5.1f} deg off (median), "
                     f"{100 * np.mean(e <= 15):.0f} % within 15" if len(e) else f"  cast shadows {label}: never fired")
    if rows and "fused_guessed" in rows[0]:
        g, t = (np.array([r[k] for r in rows]) for k in ("fused_guessed", "fused_true"))
        out = np.array([not r["sun_in_view"] for r in rows])
        for key, e in (("guessed", g), ("true", t)):
            lines.append(f"  fused default through the {key + ' pose':<13}: {np.median(e):5.1f} / {e.mean():5.1f} deg "
                         f"(median / mean), {100 * np.mean(e <= 15):.0f} % within 15; sun out of view "
                         f"{np.median(e[out]) if out.any() else float('nan'):5.1f} (n {int(out.sum())})")
        lines.append(f"  through the true pose: {int(np.sum(t < g - 2))} plates better and {int(np.sum(t > g + 2))} "
                     "worse by over 2 deg")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data", nargs="+", help="folders of held-out panoramas (sunlit render ... val-panoramas.yaml)")
    ap.add_argument("--fused", action="store_true",
                    help="also the fused default on each plate, as it comes and with its true pose (about 2 s a plate)")
    ap.add_argument("--out", help="also write the report here")
    a = ap.parse_args(argv)
    return common.emit(report_lines(plate_rows(a.data, a.fused)), a.out)


if __name__ == "__main__":
    sys.exit(main())
