"""``sunlit eval estimator --method fused``: every cue and every fusion on the same footage, by elevation,
static against moving camera and sun in view or not, with the confidence's rank correlation with the error.

On the validation split it can also choose the fusion's calibration (``--calibrate``: the network votes'
widths and the sky likelihood's temperature, from a small grid, by the fused median error and the
confidence's rank correlation) and record it with the validation figures in the fusion card; on the test split
it records the test figures beside them (``--record-card test``), choosing nothing.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .core.errors import InputError
from .core.geometry import angular_error_deg, camera_to_world, elevation_azimuth, sun_vector
from .core.inference import fusion_card, fusion_card_path

BANDS = ((0.0, 15.0, "el < 15"), (15.0, 35.0, "15 <= el < 35"), (35.0, 91.0, "el >= 35"))
SIGMA_GRID = {"four-stage": (25.0, 40.0, 60.0, 90.0), "e2e": (20.0, 30.0, 45.0, 60.0, 90.0)}
TEMPERATURE_GRID = (1.0, 3.0, 10.0, 30.0)


def naive_rule(frames, poses, hfovs) -> np.ndarray:
    """The maintainers' naive rule: the centroid of the saturated pixels (mean over frames, in the world),
    else 20 deg up due north."""
    from .evaluate import naive_sun

    v = []
    for img, R, hf in zip(frames, poses, hfovs):
        if np.sum(np.all(np.asarray(img) >= 250, axis=-1)) >= 3:
            v.append(camera_to_world(naive_sun(img, hf), R))
    if not v:
        return sun_vector(20.0, 0.0)
    m = np.mean(v, axis=0)
    return m / np.linalg.norm(m)


def _one(s: Path, fs_model, e2e_model, seed: int) -> dict:
    """Networks, cues and the naive rule on one sequence (the fusion is redone cheaply per calibration)."""
    from .core.e2e import estimate_sequence_e2e
    from .core.four_stage import estimate_sequence
    from .core.fusion import physical_cues
    from .evaluate import load_eval_sequence

    fo, truth, _, path_kind = load_eval_sequence(s, seed, 160)
    fo_e = fo if e2e_model.work_width == 160 else load_eval_sequence(s, seed, e2e_model.work_width)[0]
    t0 = time.perf_counter()
    fs = estimate_sequence(fo, fs_model, 32, seed)
    t1 = time.perf_counter()
    e2 = estimate_sequence_e2e(fo_e, e2e_model, seed)
    t2 = time.perf_counter()
    cues = physical_cues(fo, seed)  # untempered: each calibration tempers the sky cue itself
    t3 = time.perf_counter()
    poses_path = s / "poses.json"
    meta = json.loads(poses_path.read_text()) if poses_path.is_file() else {}
    static = path_kind == "static" or all(np.allclose(R, fo.poses[0]) for R in fo.poses)
    return {
        "name": s.name,
        "truth": truth,
        "elevation": float(elevation_azimuth(truth)[0]),
        "static": static,
        "sun_in_view": bool(meta.get("sun_in_view", False)),
        "path": path_kind,
        "footage": fo,
        "nets": {"four-stage": fs, "e2e": e2},
        "cues": cues,
        "naive": naive_rule(fo.frames, fo.poses, fo.hfovs),
        "time": {"four-stage_s": t1 - t0, "e2e_s": t2 - t1, "cues_s": t3 - t2},
    }


def _fuse_one(r: dict, net: str, sigma: float, temperature: float):
    """The fusion of one sequence's cached network result and cues, as :func:`estimator.core.fusion.run_estimate`
    makes it with this calibration (the same :meth:`estimator.core.cues.Cue.tempered` widening of the sky)."""
    import copy

    from .core.fusion import apply_cues

    cues = [copy.copy(c.tempered(temperature) if c.name == "sky" else c) for c in r["cues"]]
    return apply_cues(copy.copy(r["nets"][net]), r["footage"], network_sigma_deg=sigma, cues=cues)


def _summary(err: np.ndarray) -> dict:
    err = np.asarray(err, dtype=np.float64)
    if err.size == 0:
        return {"n": 0}
    return {
        "n": int(err.size),
        "median": float(np.median(err)),
        "mean": float(np.mean(err)),
        "within_15": float(np.mean(err <= 15) * 100),
        "within_30": float(np.mean(err <= 30) * 100),
    }


def _spearman(a, b) -> float:
    from scipy.stats import spearmanr

    if len(a) < 3 or np.std(a) == 0 or np.std(b) == 0:
        return float("nan")
    return float(spearmanr(a, b).statistic)


def _breakdown(rows: list[dict], err: np.ndarray) -> dict:
    out = {"all": _summary(err)}
    el = np.array([r["elevation"] for r in rows])
    for lo, hi, name in BANDS:
        out[name] = _summary(err[(el >= lo) & (el < hi)])
    st = np.array([r["static"] for r in rows])
    out["static camera"], out["moving camera"] = _summary(err[st]), _summary(err[~st])
    sv = np.array([r["sun_in_view"] for r in rows])
    out["sun in view"], out["sun not in view"] = _summary(err[sv]), _summary(err[~sv])
    return out


def _fused_errors(rows, net, sigma, temperature):
    fused = [_fuse_one(r, net, sigma, temperature) for r in rows]
    err = np.array([float(angular_error_deg(f.sun_world, r["truth"])) for f, r in zip(fused, rows)])
    conf = np.array([f.confidence for f in fused])
    return fused, err, conf


def evaluate_fused(
    data_dirs,
    out_dir="eval-fused",
    seed: int = 0,
    progress: bool = True,
    calibrate: bool = False,
    record: str | None = None,
    split_name: str | None = None,
) -> dict:
    """The report (see the module docstring). ``record``: ``validation`` (with ``calibrate``) or ``test``."""
    from tqdm import tqdm

    from .core.e2e import load_e2e_model
    from .core.inference import load_model
    from .evaluate import find_sequences
    from .plots import save_figure
    from .stats import plot_cumulative

    if record not in (None, "validation", "test"):
        raise InputError("--record-card: validation or test")
    if record == "validation" and not calibrate:
        raise InputError("--record-card validation: only with --calibrate (the validation split chooses)")
    if record == "test" and calibrate:
        raise InputError("--calibrate on the test split: the test split is reported, never chosen on")
    fs_model, e2e_model = load_model(None), load_e2e_model(None)
    seqs = find_sequences(data_dirs)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = [
        _one(s, fs_model, e2e_model, seed)
        for s in tqdm(seqs, desc="eval fused", unit="seq", disable=not progress)
    ]
    truth = [r["truth"] for r in rows]
    errs: dict[str, np.ndarray] = {}
    for net in ("four-stage", "e2e"):
        errs[net] = np.array(
            [float(angular_error_deg(r["nets"][net].sun_world, t)) for r, t in zip(rows, truth)]
        )
    errs["naive rule"] = np.array([float(angular_error_deg(r["naive"], t)) for r, t in zip(rows, truth)])
    fired = {}
    for name in ("visible_sun", "glare", "sky"):
        cue_err = []
        for r, t in zip(rows, truth):
            c = next(c for c in r["cues"] if c.name == name)
            cue_err.append(float(angular_error_deg(c.sun_world, t)) if c.fired else np.nan)
        cue_err = np.array(cue_err)
        fired[name] = ~np.isnan(cue_err)
        errs[f"{name} (where fired)"] = cue_err[fired[name]]

    card = dict(fusion_card())
    calibration = []
    if calibrate:
        for net in ("four-stage", "e2e"):
            for sigma in SIGMA_GRID[net]:
                for temp in TEMPERATURE_GRID:
                    _, e, c = _fused_errors(rows, net, sigma, temp)
                    calibration.append(
                        {
                            "network": net,
                            "network_sigma_deg": sigma,
                            "sky_temperature": temp,
                            "median_deg": float(np.median(e)),
                            "mean_deg": float(np.mean(e)),
                            "spearman_error_vs_uncertainty": _spearman(e, 1 - c),
                        }
                    )
        # accuracy first (the mean of the median and the mean error: a median of 48 sequences alone jumps by
        # degrees between neighbouring settings); among settings within 0.5 deg of the best, the best-ranking
        # confidence, then the e2e network (it keeps the default estimate under 1.5 s)
        for c in calibration:
            c["score_deg"] = 0.5 * (c["median_deg"] + c["mean_deg"])
        best = min(c["score_deg"] for c in calibration)
        near = [c for c in calibration if c["score_deg"] <= best + 0.5]
        choice = max(
            near,
            key=lambda c: (
                np.nan_to_num(c["spearman_error_vs_uncertainty"], nan=-1),
                c["network"] == "e2e",
                -c["score_deg"],
            ),
        )
        card.update(
            {
                "network": choice["network"],
                "network_sigma_deg": {
                    n: (
                        choice["network_sigma_deg"]
                        if n == choice["network"]
                        else min(
                            (
                                c
                                for c in calibration
                                if c["network"] == n and c["sky_temperature"] == choice["sky_temperature"]
                            ),
                            key=lambda c: c["score_deg"],
                        )["network_sigma_deg"]
                    )
                    for n in ("four-stage", "e2e")
                },
                "sky_temperature": choice["sky_temperature"],
            }
        )
    net_default = card.get("network", "e2e")
    sigmas = card.get("network_sigma_deg", {})
    temp = float(card.get("sky_temperature", 1.0))
    fused_res = {}
    conf = {}
    for net in ("four-stage", "e2e"):
        f, e, c = _fused_errors(rows, net, float(sigmas.get(net, 40.0)), temp)
        errs[f"fused ({net})"] = e
        conf[net] = c
        fused_res[net] = f
    key = f"fused ({net_default})"
    uncertain = np.array([f.uncertain for f in fused_res[net_default]])
    rank = {
        f"{key}: error vs 1 - confidence": _spearman(errs[key], 1 - conf[net_default]),
        "four-stage: error vs spread_deg": _spearman(
            errs["four-stage"], [r["nets"]["four-stage"].spread_deg for r in rows]
        ),
        "e2e: error vs spread_deg": _spearman(errs["e2e"], [r["nets"]["e2e"].spread_deg for r in rows]),
    }
    per = {k: _breakdown(rows, v) for k, v in errs.items() if len(v) == len(rows)}
    summary_cues = {k: _summary(v) for k, v in errs.items() if len(v) != len(rows)}
    split = split_name or ("validation" if calibrate else "test" if record == "test" else "evaluation")
    lines = [
        f"fused estimator on {len(rows)} sequences ({split}; {int(sum(r['static'] for r in rows))} static, "
        f"{int(sum(r['sun_in_view'] for r in rows))} with the sun in view, "
        f"{int(sum(r['elevation'] < 15 for r in rows))} with the sun below 15 deg)",
        f"fusion: network {net_default}, network sigma {sigmas}, sky temperature {temp}",
        "",
        "sequence error, degrees: median / mean / % within 15 / % within 30",
    ]
    groups = [
        "all",
        *[b[2] for b in BANDS],
        "static camera",
        "moving camera",
        "sun in view",
        "sun not in view",
    ]
    for k, br in per.items():
        a = br["all"]
        lines.append(
            f"  {k:<20} all {a['median']:.1f}/{a['mean']:.1f}/{a['within_15']:.0f}/{a['within_30']:.0f}"
        )
    lines += ["", "by group (median, degrees; n):"]
    header = f"  {'':<20} " + " ".join(f"{g[:15]:>16}" for g in groups)
    lines.append(header)
    for k, br in per.items():
        lines.append(
            f"  {k:<20} "
            + " ".join(
                f"{br[g]['median']:>10.1f} ({br[g]['n']:>2d})" if br[g]["n"] else f"{'-':>16}" for g in groups
            )
        )
    lines += ["", "cues where they fired:"]
    for name in ("visible_sun", "glare", "sky"):
        s_ = summary_cues.get(f"{name} (where fired)", {"n": 0})
        lines.append(
            f"  {name:<12} fired on {int(fired[name].sum())} of {len(rows)}"
            + (
                f": median {s_['median']:.1f}, mean {s_['mean']:.1f}, {s_['within_15']:.0f} % within 15, "
                f"{s_['within_30']:.0f} % within 30"
                if s_["n"]
                else ""
            )
        )
    lines += ["", "rank correlation (Spearman) with the error:"]
    lines += [f"  {k}: {v:.2f}" for k, v in rank.items()]
    lines.append(
        f"  uncertain: {int(uncertain.sum())} of {len(rows)}; median error "
        f"{np.median(errs[key][uncertain]) if uncertain.any() else float('nan'):.1f} where uncertain, "
        f"{np.median(errs[key][~uncertain]) if (~uncertain).any() else float('nan'):.1f} where not"
    )
    t = {k: float(np.mean([r["time"][k] for r in rows])) for k in rows[0]["time"]}
    lines.append("time per sequence: " + ", ".join(f"{k[:-2]} {1000 * v:.0f} ms" for k, v in t.items()))
    plot_cumulative(
        {k: v for k, v in errs.items() if len(v) == len(rows)},
        out / "cumulative_error.png",
        f"Cues and fusion on {split} footage: cumulative angular error",
    )
    _plot_confidence(errs[key], conf[net_default], uncertain, out / "confidence.png", key, save_figure)
    lines.append(
        f"plots: {out / 'cumulative_error.png'}, {out / 'confidence.png'}; report: {out / 'report.json'}"
    )
    seq_rows = []
    for i, r in enumerate(rows):
        f = fused_res[net_default][i]
        seq_rows.append(
            {
                "sequence": r["name"],
                "elevation_deg": r["elevation"],
                "static": r["static"],
                "sun_in_view": r["sun_in_view"],
                "path": r["path"],
                **{f"{k}_deg": float(v[i]) for k, v in errs.items() if len(v) == len(rows)},
                "confidence": float(f.confidence),
                "uncertain": bool(f.uncertain),
                "cues": {
                    c.name: {"fired": bool(c.fired), "sigma_deg": float(c.sigma_deg)} for c in r["cues"]
                },
            }
        )
    report = {
        "split": split,
        "data": [str(d) for d in data_dirs],
        "by_group": per,
        "cues": summary_cues,
        "fired": {k: int(v.sum()) for k, v in fired.items()},
        "rank_correlation": rank,
        "uncertain": int(uncertain.sum()),
        "calibration": calibration,
        "fusion": {"network": net_default, "network_sigma_deg": sigmas, "sky_temperature": temp},
        "timing_ms": {k: 1000 * v for k, v in t.items()},
        "sequences": seq_rows,
        "evaluated": time.strftime("%Y-%m-%d %H:%M"),
    }
    (out / "report.json").write_text(json.dumps(report, indent=2))
    report["text"] = "\n".join(lines)
    (out / "report.txt").write_text(report["text"] + "\n")
    if record:
        _record(card, record, report, key)
    return report


def _record(card: dict, split: str, report: dict, key: str) -> None:
    """Validation or test figures of every method into the fusion card (``--method auto`` compares the test
    figures of the fused estimator with the networks' alone)."""
    card[f"{split}_figures"] = {k: v["all"] for k, v in report["by_group"].items()}
    card[f"{split}_rank_correlation"] = report["rank_correlation"]
    card[f"{split}_data"] = report["data"]
    card["fused_key"] = key
    _write_json(fusion_card_path(), card)
    record_network_cards(report, split)


def record_network_cards(report: dict, split: str) -> None:
    """Each shipped network's figures on this split (overall and by group: elevation band, static or moving
    camera, sun in view) into its own model card under ``validation`` or ``test``; ``--method auto``
    compares the networks' test figures."""
    from .core.inference import model_card, shipped_model

    for method in ("four-stage", "e2e"):
        path = shipped_model(method)
        if path is None or method not in report["by_group"]:
            continue
        card = model_card(path)
        card[split] = {"data": report["data"], "evaluated": report["evaluated"], "by_group": report["by_group"][method]}
        _write_json(path.with_suffix(".json"), card)


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2))
    tmp.replace(path)


def _plot_confidence(err, conf, uncertain, out: Path, label: str, save_figure) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4), dpi=120)
    ax.scatter(conf[~uncertain], err[~uncertain], s=18, label="confident")
    ax.scatter(conf[uncertain], err[uncertain], s=18, marker="x", label="uncertain: true")
    ax.set_xlabel("confidence")
    ax.set_ylabel("angular error (deg)")
    ax.set_title(f"{label}: does the confidence rank the errors?", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, out)
