"""``sunlit eval estimator --method fused``: every cue and every fusion on the same footage, by elevation, by
camera kind (pans, locked-off plates, random views, rendered sequences) and sun in view or not, with the
confidence's rank correlation with the error, its Brier score and its reliability curve.

On the validation split it can also choose the fusion's calibration (``--calibrate``): every cue's width floor
and outlier rate per camera kind by maximum likelihood on its errors, the network, and the confidence's map per
camera kind so that it means what it says; and record it with the validation figures in the fusion card. On the
test split it records the test figures beside them (``--record-fusion-card test``), choosing nothing.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .core.defaults import CROPS_PER_FRAME, WORK_WIDTH
from .core.errors import InputError
from .core.fusion import FUSED_CUES, PHYSICAL_CUES, card_cues, cue_poses
from .core.geometry import angular_error_deg
from .core.inference import choose_default_method, fusion_card, fusion_card_path
from .outputs import PendingOutputs

BANDS = ((0.0, 15.0, "el < 15"), (15.0, 35.0, "15 <= el < 35"), (35.0, 91.0, "el >= 35"))
# the report's camera kinds: datagen's rendered paths by what they are to a user
KIND_LABELS = {"panorama": "random", "driving": "walk", "continuous_pan": "pan 3-D", "orbit": "orbit"}


def _one(s: Path, fs_model, e2e_model, seed: int, path: str | None = None) -> dict:
    """Networks, cues and the naive rule on one sequence, or on one footage kind cut from a panorama
    (``path``, :func:`estimator.evaluate.panorama_sequence`); the fusion is redone cheaply per calibration."""
    from .core.e2e import estimate_sequence_e2e
    from .core.four_stage import estimate_sequence
    from .core.fusion import physical_cues
    from .evaluate import load_eval_sequence, naive_rule

    ev = load_eval_sequence(s, seed, WORK_WIDTH, path)
    fo, truth = ev.footage, ev.truth
    fo_e = fo if e2e_model.work_width == WORK_WIDTH else load_eval_sequence(s, seed, e2e_model.work_width, path)[0]
    t0 = time.perf_counter()
    fs = estimate_sequence(fo, fs_model, CROPS_PER_FRAME, seed)
    t1 = time.perf_counter()
    e2 = estimate_sequence_e2e(fo_e, e2e_model, seed)
    t2 = time.perf_counter()
    cues = physical_cues(fo, seed, names=PHYSICAL_CUES)  # every cue, untempered: each fusion picks, tempers
    t3 = time.perf_counter()
    static = ev.kind == "static" or all(np.allclose(R, fo.poses[0]) for R in fo.poses)
    cue_frames, R_f = cue_poses(fo)
    return {
        "name": s.name if path is None else f"{s.name}/{path}",
        "folder": str(s.parent),
        "truth": truth,
        "R_f": R_f,  # R_fusion_from_world: the cues' suns are in the fusion frame
        "elevation": ev.elevation_deg,
        "static": static,
        "sun_in_view": ev.sun_in_view,
        "path": "static" if static and ev.kind in ("panorama", "sequence") else KIND_LABELS.get(ev.kind, ev.kind),
        "footage": fo,
        "nets": {"four-stage": fs, "e2e": e2},
        "cues": cues,
        "naive": R_f.T @ naive_rule(fo.frames, cue_frames, fo.hfovs),  # its fallback is "up", so level frames
        "time": {"four-stage_s": t1 - t0, "e2e_s": t2 - t1, "cues_s": t3 - t2},
    }


SCENE_CUES = ("cast_shadows",)  # cues read from the scene, not the sky: calibrated across scene families too


def _scene_cue_one(s: Path, seed: int, path: str | None = None) -> dict:
    """The scene cues alone (:data:`SCENE_CUES`) on one piece of footage, for their calibration across scene
    families (``--scene-cue-data``): no networks, no sky."""
    from .core.fusion import physical_cues
    from .evaluate import load_eval_sequence

    ev = load_eval_sequence(s, seed, WORK_WIDTH, path)
    _, R_f = cue_poses(ev.footage)
    return {"name": s.name if path is None else f"{s.name}/{path}", "truth": ev.truth, "R_f": R_f,
            "footage": ev.footage, "cues": physical_cues(ev.footage, seed, names=SCENE_CUES)}


def _fuse_one(r: dict, net: str, sigma: float, temperature: float = 1.0, card: dict | None = None):
    """The fusion of one sequence's cached network result and cues, as :func:`estimator.core.fusion.run_estimate`
    makes it with this calibration (the same :meth:`estimator.core.cues.Cue.tempered` widening of the sky, the
    card's cue calibration and confidence map for the sequence's camera kind)."""
    from .core.fusion import apply_cues, camera_kind, confidence_map_for, cue_calibration_for

    kind = camera_kind(r["footage"])
    card = card or {}
    names = set(card_cues(card))  # the physical cues this card fuses
    cues = [c.tempered(temperature) if c.name == "sky" else c for c in r["cues"] if c.name in names]
    return apply_cues(r["nets"][net], r["footage"], network_sigma_deg=sigma, cues=cues,
                      calibration=cue_calibration_for(card.get("cue_calibration"), kind),
                      confidence_map=confidence_map_for(card.get("confidence_calibration"), kind))


SIGMA_FLOORS_DEG = (2.0, 3.0, 4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0, 80.0)
OUTLIER_RATES = (0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
CONFIDENCE_MAP_FEATURES = ("log_odds", "log_rms", "visible_sun", "glare", "sky", "cast_shadows",
                           "network_gap", "visible_sun_gap", "glare_gap", "sky_gap", "cast_shadows_gap")
CONFIDENCE_MAP_C = 0.1  # the logistic maps' inverse L2 strength (cross-validated on the validation footage)
MIN_MAP_ANSWERS = 40  # a confidence map of its own for a camera kind with at least this many validation answers
MIN_FIRED = 6  # a cue that fired on fewer validation sequences of a kind keeps the built-in width and rate
CROSS_FIT_FOLDS = 4  # folds of the calibration's cross-validated figures (and of a cross-fitted map)


def _vmf_log_density(theta, sigma_deg):
    """Log density per steradian of a von Mises-Fisher distribution with angular width ``sigma_deg`` at
    angles ``theta`` (radians) from its mean."""
    k = 1.0 / np.radians(sigma_deg) ** 2
    return np.log(k / (2 * np.pi * -np.expm1(-2 * k))) + k * (np.cos(theta) - 1)


def fit_mixture(errors_deg, own_sigma_deg) -> dict:
    """Maximum likelihood on validation footage of a cue's width floor and outlier rate: its errors as a
    mixture of a von Mises-Fisher spread of width ``max(own width, floor)`` and a uniform outlier over the
    sphere, on the grid :data:`SIGMA_FLOORS_DEG` x :data:`OUTLIER_RATES`."""
    th = np.radians(np.asarray(errors_deg, dtype=np.float64))
    own = np.asarray(own_sigma_deg, dtype=np.float64)
    best = None
    for f in SIGMA_FLOORS_DEG:
        lv = _vmf_log_density(th, np.maximum(own, f))
        for eps in OUTLIER_RATES:
            ll = float(np.sum(np.logaddexp(np.log1p(-eps) + lv, np.log(eps / (4 * np.pi)))))
            if best is None or ll > best[0]:
                best = (ll, f, eps)
    return {"sigma_deg": best[1], "outlier": best[2], "n": int(th.size)}


def fit_axial_mixture(errors_deg, own_sigma_deg) -> dict:
    """:func:`fit_mixture` for a cue of the azimuth's axis alone (the cast shadows): its axial errors (0 to 90
    deg) as a von Mises distribution of twice the error, of width ``max(own width, floor)``, and a uniform
    outlier."""
    from scipy.special import i0e

    from .core.cast_shadows import axial_kappa

    e = np.radians(np.asarray(errors_deg, dtype=np.float64))
    own = np.asarray(own_sigma_deg, dtype=np.float64)
    best = None
    for f in SIGMA_FLOORS_DEG:
        k = np.array([axial_kappa(s) for s in np.maximum(own, f)])
        lv = np.log(2.0 / np.pi) + k * (np.cos(2 * e) - 1.0) - np.log(i0e(k))  # density over 0..pi/2
        for eps in OUTLIER_RATES:
            ll = float(np.sum(np.logaddexp(np.log1p(-eps) + lv, np.log(eps * 2.0 / np.pi))))
            if best is None or ll > best[0]:
                best = (ll, f, eps)
    return {"sigma_deg": best[1], "outlier": best[2], "n": int(e.size)}


def cue_error_deg(cue, r: dict) -> float:
    """A fired cue's error on a row: the angle from its sun to the truth, or for an axis of azimuths (the cast
    shadows) the axial azimuth error."""
    from .core.cast_shadows import axial_error_deg

    R_f = r["R_f"] if "R_f" in r else cue_poses(r["footage"])[1]  # the cues' frame
    if cue.detail.get("axial"):
        return axial_error_deg(cue.detail["axis_azimuth_deg"], R_f @ np.asarray(r["truth"]))
    return float(angular_error_deg(R_f.T @ cue.sun_world, r["truth"]))


def fit_cue_calibration(rows: list[dict], scene_rows: list[dict] = ()) -> dict:
    """Per camera kind (:func:`estimator.core.fusion.camera_kind`) and cue (each network, the visible sun,
    the glare, the sky, the cast shadows), the width floor and outlier rate of :func:`fit_mixture` from the
    cue's errors where it fired: what ``calibrate_cue`` applies at run time. ``scene_rows``
    (:func:`_scene_cue_one`: footage of other scene families) add their errors to the scene cues'
    (:data:`SCENE_CUES`), so that a cue read from the scene is trusted as it fares across scenes, not only in the
    validation family."""
    from .core.fusion import CAMERA_KINDS, PHYSICAL_CUES, camera_kind

    out = {}
    kinds = [camera_kind(r["footage"]) for r in rows]
    scene_kinds = [camera_kind(r["footage"]) for r in scene_rows]
    for kind in CAMERA_KINDS:
        sel = [r for r, k in zip(rows, kinds) if k == kind]
        scene_sel = [r for r, k in zip(scene_rows, scene_kinds) if k == kind]
        cal = {}
        for net in ("four-stage", "e2e"):
            e = [float(angular_error_deg(r["nets"][net].sun_world, r["truth"])) for r in sel]
            if len(e) >= MIN_FIRED:
                cal[f"network:{net}"] = fit_mixture(e, np.zeros(len(e)))
        for name in PHYSICAL_CUES:
            pool = sel + scene_sel if name in SCENE_CUES else sel
            fired = [(c, r) for r in pool for c in r["cues"] if c.name == name and c.fired]
            if len(fired) < MIN_FIRED:
                continue
            e = [cue_error_deg(c, r) for c, r in fired]
            fit = fit_axial_mixture if name == "cast_shadows" else fit_mixture
            cal[name] = fit(e, [c.sigma_deg for c, _ in fired])
        out[kind] = cal
    return out


def fit_confidence_map(rows: list[dict], fused: list, err, features=None) -> dict:
    """Per camera kind, the logistic map of :func:`estimator.core.fusion.map_confidence` from ``features`` of
    :func:`estimator.core.fusion.confidence_features` to "within ``CONFIDENCE_RADIUS_DEG``", fitted on
    validation footage (L2-regularised), and one over every kind together (``all``), which a kind with fewer
    than :data:`MIN_MAP_ANSWERS` answers (or with only hits or only misses) takes instead."""
    from sklearn.linear_model import LogisticRegression

    from .core.fusion import CAMERA_KINDS, CONFIDENCE_RADIUS_DEG, camera_kind

    out = {}
    features = CONFIDENCE_MAP_FEATURES if features is None else features
    kinds = np.array([camera_kind(r["footage"]) for r in rows])
    X = np.array([[f.confidence_features[n] for n in features] for f in fused], dtype=np.float64)
    y = np.asarray(err) <= CONFIDENCE_RADIUS_DEG
    for kind in ("all", *CAMERA_KINDS):  # "all": the map of the kinds with too few answers of their own
        m = np.ones(len(kinds), bool) if kind == "all" else kinds == kind
        if m.sum() < MIN_MAP_ANSWERS or y[m].all() or not y[m].any():
            continue
        lr = LogisticRegression(C=CONFIDENCE_MAP_C).fit(X[m], y[m])
        out[kind] = {"b": float(lr.intercept_[0]), "w": {n: float(w) for n, w in zip(features, lr.coef_[0])},
                     "n": int(m.sum())}
    return out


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
    kinds = np.array([r["path"] for r in rows])
    for k in dict.fromkeys(kinds):  # camera kinds in the order met, each by sun in view or not
        m = kinds == k
        out[f"{k}"] = _summary(err[m])
        out[f"{k}, sun in view"], out[f"{k}, sun not in view"] = _summary(err[m & sv]), _summary(err[m & ~sv])
    return out


def calibration_figures(err, conf, radius_deg: float = 15.0, bins: int = 5) -> dict:
    """Does the confidence mean what it says? The Brier score of ``conf`` as the probability of an error
    within ``radius_deg``, the share within it of the answers given with confidence >= 0.8, and the reliability
    curve (mean confidence against the hit rate in ``bins`` equal-width bins)."""
    err, conf = np.asarray(err, dtype=np.float64), np.asarray(conf, dtype=np.float64)
    if err.size == 0:
        return {"n": 0}
    hit = (err <= radius_deg).astype(np.float64)
    sure = conf >= 0.8
    edges = np.linspace(0, 1, bins + 1)
    idx = np.clip(np.digitize(conf, edges[1:-1]), 0, bins - 1)
    curve = [{"confidence": float(conf[idx == b].mean()), "hit_rate": float(hit[idx == b].mean()),
              "n": int((idx == b).sum())} for b in range(bins) if (idx == b).any()]
    return {"n": int(err.size), "brier": float(np.mean((conf - hit) ** 2)), "hit_rate": float(hit.mean()),
            "mean_confidence": float(conf.mean()), "sure_n": int(sure.sum()),
            "sure_within": float(hit[sure].mean()) if sure.any() else None, "curve": curve}


def calibration_by_group(rows: list[dict], err, conf) -> dict:
    """:func:`calibration_figures` over all the footage and by camera kind."""
    kinds = np.array([r["path"] for r in rows])
    out = {"all": calibration_figures(err, conf)}
    for k in dict.fromkeys(kinds):
        out[k] = calibration_figures(err[kinds == k], conf[kinds == k])
    return out


def _fused_errors(rows, net, sigma, temperature, card=None):
    fused = [_fuse_one(r, net, sigma, temperature, card) for r in rows]
    err = np.array([float(angular_error_deg(f.sun_world, r["truth"])) for f, r in zip(fused, rows)])
    conf = np.array([f.confidence for f in fused])
    return fused, err, conf


def check_record_arguments(calibrate: bool, record: str | None) -> None:
    """The split rules of ``--calibrate`` and ``--record-fusion-card``: validation chooses, test only reports."""
    if record not in (None, "validation", "test"):
        raise InputError("--record-fusion-card: validation or test")
    if record == "validation" and not calibrate:
        raise InputError("--record-fusion-card validation: only with --calibrate (the validation split chooses)")
    if record == "test" and calibrate:
        raise InputError("--calibrate on the test split: the test split is reported, never chosen on")


def method_errors(rows: list[dict]) -> tuple[dict, dict]:
    """(errors in degrees per method: each network, the naive rule, each cue where it fired; which sequences
    each cue fired on)."""
    truth = [r["truth"] for r in rows]
    errs: dict[str, np.ndarray] = {}
    for net in ("four-stage", "e2e"):
        errs[net] = np.array([float(angular_error_deg(r["nets"][net].sun_world, t)) for r, t in zip(rows, truth)])
    errs["naive rule"] = np.array([float(angular_error_deg(r["naive"], t)) for r, t in zip(rows, truth)])
    fired = {}
    for name in PHYSICAL_CUES:
        cue_err = []
        for r in rows:
            c = next((c for c in r["cues"] if c.name == name), None)
            cue_err.append(cue_error_deg(c, r) if c is not None and c.fired else np.nan)
        cue_err = np.array(cue_err)
        fired[name] = ~np.isnan(cue_err)
        errs[f"{name} (where fired)"] = cue_err[fired[name]]
    return errs, fired


def piece_source(r: dict) -> str:
    """The footage a piece was cut from (its folder and panorama or walk): the pieces of one panorama (its
    pan, plate and random views) share a sky and a scene, so they fall in one fold together."""
    return f"{r.get('folder') or ''}/{r['name'].split('/')[0]}"


def fold_labels(rows: list[dict], folds: int, seed: int = 0) -> np.ndarray:
    """Each piece's fold of ``folds`` by :func:`piece_source`, the sources dealt out in a seeded random
    order."""
    sources = sorted({piece_source(r) for r in rows})
    order = np.random.default_rng(seed).permutation(len(sources))
    fold_of = {sources[j]: i % folds for i, j in enumerate(order)}
    return np.array([fold_of[piece_source(r)] for r in rows])


def out_of_fold_fusion(rows: list[dict], net: str, cues=FUSED_CUES, scene_rows: list[dict] = (),
                       folds: int = CROSS_FIT_FOLDS) -> tuple[list, np.ndarray]:
    """Every piece fused with the cues' calibration (:func:`fit_cue_calibration`) fitted on the folds that do
    not hold it (:func:`fold_labels`), without a confidence map: (fused results, errors). Their confidence
    features are what a piece's features are on footage the calibration never saw, which the confidence's map
    is fitted on (:func:`fit_calibration`)."""
    lab = fold_labels(rows, folds)
    fused: list = [None] * len(rows)
    err = np.full(len(rows), np.nan)
    for k in range(folds):
        held = np.flatnonzero(lab == k)
        if held.size == 0:
            continue
        cal = {"cues": list(cues), "sky_temperature": 1.0,
               "cue_calibration": fit_cue_calibration([r for r, j in zip(rows, lab) if j != k], scene_rows)}
        f, e, _ = _fused_errors([rows[i] for i in held], net, None, 1.0, cal)
        for i, fi, ei in zip(held, f, e):
            fused[i], err[i] = fi, ei
    return fused, err


def fit_calibration(rows: list[dict], near_deg: float = 0.5, cues=FUSED_CUES,
                    scene_rows: list[dict] = (), cross_fit: int = 0) -> tuple[dict, list[dict]]:
    """The fusion's calibration on the validation split: every cue's width floor and outlier rate per camera
    kind (:func:`fit_cue_calibration`); the network whose fusion scores best by
    :func:`estimator.core.inference.method_score_deg` (the mean of the median and the mean error), the e2e
    network where it is within ``near_deg`` (it keeps the default estimate fast); then the confidence's map per
    camera kind on that fusion (:func:`fit_confidence_map`), in sample. With ``cross_fit`` folds, the map is
    fitted on the pieces' out-of-fold fusion instead (:func:`out_of_fold_fusion`): answers fused with cue
    widths fitted on their own errors may look better than answers on new footage will. On the 712-piece
    validation pool it made no difference (4-fold cross-validated Brier score 0.162 against 0.161 in sample,
    0.164 against 0.165 on the 528 pieces the previous card never saw; ``benchmarks/fusion_cv.py``), the cues'
    two parameters per kind being few for their hundreds of pieces, so the card's map is fitted in sample.
    ``scene_rows``: footage of other scene families for the scene cues' widths (:func:`fit_cue_calibration`).
    Returns (the card's ``network``, ``cue_calibration``, ``confidence_calibration`` and ``sky_temperature``,
    the networks' scores)."""
    from .core.inference import method_score_deg

    cal = {"cues": list(cues), "cue_calibration": fit_cue_calibration(rows, scene_rows), "sky_temperature": 1.0}
    scores, fused = [], {}
    for net in ("four-stage", "e2e"):
        f, e, _ = _fused_errors(rows, net, None, 1.0, cal)
        fused[net] = (f, e)
        scores.append({"network": net, "median_deg": float(np.median(e)), "mean_deg": float(np.mean(e)),
                       "score_deg": method_score_deg({"median": float(np.median(e)), "mean": float(np.mean(e))})})
    by = {c["network"]: c["score_deg"] for c in scores}
    cal["network"] = "e2e" if by["e2e"] <= by["four-stage"] + near_deg else "four-stage"
    f, e = fused[cal["network"]]
    if cross_fit > 1:
        f, e = out_of_fold_fusion(rows, cal["network"], cues, scene_rows, cross_fit)
    cal["confidence_calibration"] = fit_confidence_map(rows, f, e)
    return cal, scores


def cross_validated_fusion(rows: list[dict], cues=FUSED_CUES, folds: int = CROSS_FIT_FOLDS,
                           scene_rows: list[dict] = (), cross_fit: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The calibration's own figures on footage it did not see: each piece fused (with the network the fold's
    calibration picks) and its confidence stated by a calibration (:func:`fit_calibration`) fitted on the
    folds that do not hold its source (:func:`fold_labels`, dealt with another seed than the cross-fit's
    inside each training fold). Returns (errors, confidences)."""
    lab = fold_labels(rows, folds, seed=1)
    err, conf = np.full(len(rows), np.nan), np.full(len(rows), np.nan)
    for k in range(folds):
        held = np.flatnonzero(lab == k)
        if held.size == 0:
            continue
        cal, _ = fit_calibration([r for r, j in zip(rows, lab) if j != k], cues=cues, scene_rows=scene_rows,
                                 cross_fit=cross_fit)
        _, e, c = _fused_errors([rows[i] for i in held], cal["network"], None, 1.0, cal)
        err[held], conf[held] = e, c
    return err, conf


def cross_validated_lines(rows: list[dict], err: np.ndarray, conf: np.ndarray, folds: int) -> list[str]:
    """The report's lines for :func:`cross_validated_fusion`, by camera kind."""
    kinds = np.array([r["path"] for r in rows])
    lines = [f"the calibration cross-validated ({folds} folds by panorama or walk; each fused and its "
             "confidence stated by a calibration fitted on the other folds; median / mean deg, the "
             "confidence's Brier score, its mean against the share within 15 deg):"]
    for k in ["all", *dict.fromkeys(kinds)]:
        m = np.ones(len(rows), bool) if k == "all" else kinds == k
        cf = calibration_figures(err[m], conf[m])
        lines.append(f"  {k:<8} n {int(m.sum()):>4}  {np.median(err[m]):5.1f} / {np.mean(err[m]):5.1f}  "
                     f"Brier {cf['brier']:.3f}  stated {100 * np.mean(conf[m]):3.0f} %, achieved "
                     f"{100 * np.mean(err[m] <= 15):3.0f} %")
    return lines


def data_provenance(data_dirs) -> list[dict]:
    """What each evaluated folder is, from its ``dataset.yaml``: recipe (where recorded), seed, count, preset,
    the code version and a hash of the resolved configuration, so that a report names its split by seeds and
    count, not by a folder name that has named different splits."""
    import hashlib

    from .config import read_yaml

    out = []
    for d in data_dirs:
        d = Path(d)
        rec = {"path": str(d)}
        meta = d / "dataset.yaml"
        if meta.is_file():
            y = read_yaml(meta)
            rec.update({k: y.get(k) for k in ("recipe", "seed", "count", "preset", "kind", "sunlit_version")})
            rec["config_sha256"] = hashlib.sha256(json.dumps(y.get("config"), sort_keys=True).encode()).hexdigest()
        out.append(rec)
    return out


def _fused_block(rows: list[dict], errs: dict, card: dict) -> dict:
    """Both fusions with the card's calibration: their errors (into ``errs``), confidences and results, the
    default's uncertain flags and the rank correlations."""
    net_default = card.get("network", "e2e")
    sigmas = card.get("network_sigma_deg", {})
    temp = float(card.get("sky_temperature", 1.0))
    fused_res, conf = {}, {}
    for net in ("four-stage", "e2e"):
        f, e, c = _fused_errors(rows, net, float(sigmas.get(net, 40.0)), temp, card)
        errs[f"fused ({net})"], conf[net], fused_res[net] = e, c, f
    key = f"fused ({net_default})"
    rank = {
        f"{key}: error vs 1 - confidence": _spearman(errs[key], 1 - conf[net_default]),
        "four-stage: error vs spread_deg": _spearman(errs["four-stage"],
                                                     [r["nets"]["four-stage"].spread_deg for r in rows]),
        "e2e: error vs spread_deg": _spearman(errs["e2e"], [r["nets"]["e2e"].spread_deg for r in rows]),
    }
    return {"network": net_default, "sigmas": sigmas, "temperature": temp, "key": key, "results": fused_res[net_default],
            "confidence": conf[net_default], "uncertain": np.array([f.uncertain for f in fused_res[net_default]]),
            "rank": rank, "calibration": calibration_by_group(rows, errs[key], conf[net_default]),
            "calibrated_kinds": sorted(card.get("cue_calibration") or {})}


def _report_lines(rows, split, per, summary_cues, fired, fb, errs, t) -> list[str]:
    key, uncertain = fb["key"], fb["uncertain"]
    lines = [
        f"fused estimator on {len(rows)} sequences ({split}; {int(sum(r['static'] for r in rows))} static, "
        f"{int(sum(r['sun_in_view'] for r in rows))} with the sun in view, "
        f"{int(sum(r['elevation'] < 15 for r in rows))} with the sun below 15 deg)",
        f"fusion: network {fb['network']}, "
        + (f"calibrated per camera kind ({', '.join(fb['calibrated_kinds'])}; cue_calibration and "
           "confidence_calibration in the card)" if fb["calibrated_kinds"] else
           f"network sigma {fb['sigmas']}, sky temperature {fb['temperature']} (no calibration per camera kind)"),
        "",
        "sequence error, degrees: median / mean / % within 15 / % within 30",
    ]
    groups = ["all", *[b[2] for b in BANDS], "static camera", "moving camera", "sun in view", "sun not in view"]
    for k, br in per.items():
        a = br["all"]
        lines.append(f"  {k:<20} all {a['median']:.1f}/{a['mean']:.1f}/{a['within_15']:.0f}/{a['within_30']:.0f}")
    lines += ["", "by group (median, degrees; n):", f"  {'':<20} " + " ".join(f"{g[:15]:>16}" for g in groups)]
    for k, br in per.items():
        lines.append(f"  {k:<20} " + " ".join(
            f"{br[g]['median']:>10.1f} ({br[g]['n']:>2d})" if br[g]["n"] else f"{'-':>16}" for g in groups))
    lines += ["", "cues where they fired (cast_shadows: the error of its axis of azimuths, 0 to 90 deg):"]
    for name in PHYSICAL_CUES:
        s_ = summary_cues.get(f"{name} (where fired)", {"n": 0})
        lines.append(f"  {name:<12} fired on {int(fired[name].sum())} of {len(rows)}" + (
            f": median {s_['median']:.1f}, mean {s_['mean']:.1f}, {s_['within_15']:.0f} % within 15, "
            f"{s_['within_30']:.0f} % within 30" if s_["n"] else ""))
    lines += ["", "rank correlation (Spearman) with the error:"]
    lines += [f"  {k}: {v:.2f}" for k, v in fb["rank"].items()]
    lines.append(
        f"  uncertain: {int(uncertain.sum())} of {len(rows)}; median error "
        f"{np.median(errs[key][uncertain]) if uncertain.any() else float('nan'):.1f} where uncertain, "
        f"{np.median(errs[key][~uncertain]) if (~uncertain).any() else float('nan'):.1f} where not")
    kinds = list(dict.fromkeys(r["path"] for r in rows))
    if len(kinds) > 1 or kinds[0] != "panorama":
        cols = [g for k in kinds for g in (k, f"{k}, sun in view", f"{k}, sun not in view")]
        lines += ["", "by camera kind and sun in view (median, degrees; n):",
                  f"  {'':<20} " + " ".join(f"{g.replace('sun not in view', 'out').replace('sun in view', 'in'):>16}"
                                            for g in cols)]
        for k, br in per.items():
            lines.append(f"  {k:<20} " + " ".join(
                f"{br[g]['median']:>10.1f} ({br[g]['n']:>2d})" if br[g]["n"] else f"{'-':>16}" for g in cols))
    folders = by_folder(rows, errs, fb)
    if len(folders) > 1:
        lines += ["", f"by footage folder (median / mean, degrees; the Brier score of {key}'s confidence):"]
        for d, f in folders.items():
            lines.append(f"  {d:<32} n {f['n']:>3d}  {key} {f['median']:5.1f} / {f['mean']:5.1f}  e2e "
                         f"{f['e2e_median']:5.1f}  naive rule {f['naive_median']:5.1f}  Brier {f['brier']:.3f}")
    lines += ["", f"confidence of {key} (probability within 15 deg): Brier score, hit rate vs mean confidence, "
                  "answers with confidence >= 0.8 within 15 deg"]
    for g, c in fb["calibration"].items():
        if c["n"]:
            lines.append(f"  {g:<12} Brier {c['brier']:.3f}, hits {100 * c['hit_rate']:.0f} % vs confidence "
                         f"{100 * c['mean_confidence']:.0f} %, sure {c['sure_n']}: "
                         + (f"{100 * c['sure_within']:.0f} % within" if c["sure_n"] else "none"))
    lines.append("time per sequence: " + ", ".join(f"{k[:-2]} {1000 * v:.0f} ms" for k, v in t.items()))
    return lines


def by_folder(rows, errs, fb) -> dict:
    """The default's error and confidence per footage folder (a validation pool mixes scene families and
    splits): n, median and mean error, the e2e network's and the naive rule's median, the Brier score."""
    key = fb["key"]
    out = {}
    folders = list(dict.fromkeys(r.get("folder") or "(unknown)" for r in rows))
    names = [Path(d).name or d for d in folders]
    for d, name in zip(folders, names):
        m = np.array([(r.get("folder") or "(unknown)") == d for r in rows])
        e = np.asarray(errs[key])[m]
        out[name if names.count(name) == 1 else d] = {  # a folder's name, or its path where two names clash
            "n": int(m.sum()), "median": float(np.median(e)), "mean": float(np.mean(e)),
            "e2e_median": float(np.median(np.asarray(errs["e2e"])[m])),
            "naive_median": float(np.median(np.asarray(errs["naive rule"])[m])),
            "brier": calibration_figures(e, np.asarray(fb["confidence"])[m])["brier"]}
    return out


def _sequence_rows(rows, errs, fb) -> list[dict]:
    out = []
    for i, r in enumerate(rows):
        f = fb["results"][i]
        out.append({
            "sequence": r["name"], "folder": r.get("folder"), "elevation_deg": r["elevation"], "static": r["static"],
            "sun_in_view": r["sun_in_view"], "path": r["path"],
            **{f"{k}_deg": float(v[i]) for k, v in errs.items() if len(v) == len(rows)},
            "confidence": float(f.confidence), "uncertain": bool(f.uncertain),
            "cues": {c.name: {"fired": bool(c.fired), "sigma_deg": float(c.sigma_deg)} for c in r["cues"]},
        })
    return out


def eval_jobs(seqs, paths) -> list[tuple[Path, str | None]]:
    """(sequence folder, footage kind) of every piece: each panorama cut into each of ``paths``, each rendered
    sequence as it is (kind None)."""
    return [(s, p if s.name.startswith("pano_") else None) for s in seqs
            for p in (paths if s.name.startswith("pano_") else (None,))]


def evaluate_fused(
    data_dirs,
    out_dir="eval-fused",
    seed: int = 0,
    progress: bool = True,
    calibrate: bool = False,
    record: str | None = None,
    split_name: str | None = None,
    card_path=None,
    paths=("random",),
    scene_cue_data=(),
) -> dict:
    """The report (see the module docstring). ``record``: ``validation`` (with ``calibrate``) or ``test``:
    the cards this split would change are proposed beside the report (:func:`propose_cards`), never written
    over the shipped ones. ``card_path``: a fusion card to evaluate with instead of the shipped one (the
    validation run's proposal, for the test split). ``scene_cue_data``: with ``calibrate``, folders of other
    scene families whose pieces calibrate the scene cues' widths too (:func:`fit_cue_calibration`)."""
    from tqdm import tqdm

    from .core.e2e import load_e2e_model
    from .core.inference import load_model
    from .evaluate import find_sequences

    check_record_arguments(calibrate, record)
    card = dict(fusion_card()) if card_path is None else _read_card(card_path)
    fs_model, e2e_model = load_model(None), load_e2e_model(None)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    jobs = eval_jobs(find_sequences(data_dirs), paths)
    rows = [_one(s, fs_model, e2e_model, seed, p)
            for s, p in tqdm(jobs, desc="eval fused", unit="seq", disable=not progress)]
    scene_rows: list[dict] = []
    if calibrate and scene_cue_data:
        scene_jobs = eval_jobs(find_sequences(scene_cue_data), paths)
        scene_rows = [_scene_cue_one(s, seed, p)
                      for s, p in tqdm(scene_jobs, desc="scene cues", unit="seq", disable=not progress)]
    return fused_report(rows, data_dirs, out_dir, seed, calibrate, record, split_name, card, card_path, paths,
                        scene_rows, scene_cue_data)


def fused_report(rows: list[dict], data_dirs, out_dir, seed: int, calibrate: bool, record: str | None,
                 split_name: str | None, card: dict, card_path, paths, scene_rows: list[dict] = (),
                 scene_cue_data=()) -> dict:
    """:func:`evaluate_fused` from the pieces' readings (:func:`_one`, and :func:`_scene_cue_one` for
    ``scene_rows``): the calibration where asked, the report, its plots and the proposed cards."""
    from .plots import save_figure
    from .stats import plot_cumulative

    out = Path(out_dir)
    errs, fired = method_errors(rows)
    calibration = []
    if calibrate:
        chosen, calibration = fit_calibration(rows, cues=card_cues(card), scene_rows=scene_rows)
        if scene_rows:
            chosen["scene_cue_provenance"] = {"data": data_provenance(scene_cue_data), "pieces": len(scene_rows),
                                              "cues": list(SCENE_CUES)}
        card.update(chosen)
    fb = _fused_block(rows, errs, card)
    per = {k: _breakdown(rows, v) for k, v in errs.items() if len(v) == len(rows)}
    summary_cues = {k: _summary(v) for k, v in errs.items() if len(v) != len(rows)}
    split = split_name or ("validation" if calibrate else "test" if record == "test" else "evaluation")
    t = {k: float(np.mean([r["time"][k] for r in rows])) for k in rows[0]["time"]}
    lines = _report_lines(rows, split, per, summary_cues, fired, fb, errs, t)
    cross_validated = {}
    if calibrate:
        cv_err, cv_conf = cross_validated_fusion(rows, card_cues(card), CROSS_FIT_FOLDS, scene_rows)
        lines += ["", *cross_validated_lines(rows, cv_err, cv_conf, CROSS_FIT_FOLDS)]
        cross_validated = {"folds": CROSS_FIT_FOLDS, "by_kind": calibration_by_group(rows, cv_err, cv_conf),
                           "median_deg": float(np.median(cv_err)), "mean_deg": float(np.mean(cv_err))}
    if scene_rows:
        lines += ["", f"scene cues also calibrated on {len(scene_rows)} pieces of other scene families "
                      f"({', '.join(map(str, scene_cue_data))}):"]
        for name in SCENE_CUES:
            e = [cue_error_deg(c, r) for r in scene_rows for c in r["cues"] if c.name == name and c.fired]
            lines.append(f"  {name:<12} fired on {len(e)} of {len(scene_rows)}" + (
                f": median {np.median(e):.1f}, {100 * np.mean(np.asarray(e) <= 15):.0f} % within 15" if e else ""))
    lines.append(f"plots: {out / 'cumulative_error.png'}, {out / 'confidence.png'}, {out / 'calibration.png'}; "
                 f"report: {out / 'report.json'}")
    report = {
        "split": split,
        "data": [str(d) for d in data_dirs],
        "provenance": {"data": data_provenance(data_dirs), "sequences": len(rows), "eval_seed": int(seed),
                       "panorama_paths": list(paths)},
        "by_group": per,
        "cues": summary_cues,
        "fired": {k: int(v.sum()) for k, v in fired.items()},
        "rank_correlation": fb["rank"],
        "confidence_calibration": fb["calibration"],
        "by_folder": by_folder(rows, errs, fb),
        "uncertain": int(fb["uncertain"].sum()),
        "calibration": calibration,
        "cross_validated": cross_validated,
        "fusion": {"network": fb["network"], "network_sigma_deg": fb["sigmas"], "sky_temperature": fb["temperature"]},
        "timing_ms": {k: 1000 * v for k, v in t.items()},
        "sequences": _sequence_rows(rows, errs, fb),
        "evaluated": time.strftime("%Y-%m-%d %H:%M"),
    }
    with PendingOutputs() as pending:  # the report's files (and proposed cards) land together, or none does
        put = pending.in_folder(out)
        plot_cumulative({k: v for k, v in errs.items() if len(v) == len(rows)}, put("cumulative_error.png"),
                        f"Cues and fusion on {split} footage: cumulative angular error")
        _plot_confidence(errs[fb["key"]], fb["confidence"], fb["uncertain"], put("confidence.png"), fb["key"],
                         save_figure)
        _plot_reliability(fb["calibration"], put("calibration.png"), f"{fb['key']} on {split} footage", save_figure)
        put("report.json").write_text(json.dumps(report, indent=2))
        if record:
            lines += ["", *propose_cards(card, record, report, fb["key"], out, card_path, put)]
        report["text"] = "\n".join(lines)
        put("report.txt").write_text(report["text"] + "\n")
        pending.commit()
    return report


def _read_card(path) -> dict:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"--fusion-card: {path} is not a readable fusion card ({exc})") from exc


def proposed_fusion_card(card: dict, split: str, report: dict, key: str) -> dict:
    """The fusion card with this split's figures: ``validation`` (with the calibration already in ``card``)
    also names ``default_method`` by :func:`estimator.core.inference.choose_default_method`; ``test`` only adds
    its figures and where they came from (it chooses nothing)."""
    card = dict(card)
    card[f"{split}_figures"] = {k: v["all"] for k, v in report["by_group"].items()}
    card[f"{split}_rank_correlation"] = report["rank_correlation"]
    card[f"{split}_data"] = report["data"]
    card[f"{split}_provenance"] = report["provenance"]
    card["fused_key"] = key
    if split == "validation":
        card["default_method"] = choose_default_method(card["validation_figures"], key)
    else:  # a test split is scored once: shipping these figures spends it
        src = (report.get("provenance") or {}).get("data") or [{}]
        card["test_split"] = {"recipe": src[0].get("recipe"), "seed": src[0].get("seed"),
                              "count": src[0].get("count"), "status": "spent", "scored": report.get("evaluated"),
                              "folders": [{k: d.get(k) for k in ("path", "recipe", "seed", "count")} for d in src]}
    return card


def proposed_network_card(card: dict, report: dict, split: str, method: str) -> dict:
    """A shipped network's card with its figures on this split (overall and by group: elevation band, static
    or moving camera, sun in view) under ``validation`` or ``test``."""
    return {**card, split: {"data": report["data"], "provenance": report.get("provenance"),
                            "evaluated": report["evaluated"], "by_group": report["by_group"][method]}}


def propose_cards(card: dict, split: str, report: dict, key: str, out: Path, card_path=None,
                  put=None) -> list[str]:
    """``--record-fusion-card``: write the fusion card and each shipped network's card as this split would
    make them beside the report (``proposed-<name>.json``) and return the lines that show the difference from
    the shipped ones and how to ship them. The shipped cards are left alone: what ``--method auto`` runs
    changes only when a person copies a proposal over ``estimator/assets/`` and commits it. A network's card
    starts from the proposal beside ``card_path`` (the validation run's, which a test run is given) where there
    is one, so that a test proposal keeps the validation figures of the same release. ``put``: where each
    proposal's file is staged (:meth:`estimator.outputs.PendingOutputs.in_folder`), else written in place."""
    import difflib

    from .core.inference import model_card, shipped_model

    proposals = [(fusion_card_path(), proposed_fusion_card(card, split, report, key))]
    for method in ("four-stage", "e2e"):
        path = shipped_model(method)
        if path is not None and method in report["by_group"]:
            shipped = path.with_suffix(".json")
            beside = Path(card_path).with_name(f"proposed-{shipped.name}") if card_path else None
            base = json.loads(beside.read_text()) if beside is not None and beside.is_file() else model_card(path)
            proposals.append((shipped, proposed_network_card(base, report, split, method)))
    lines = [f"proposed cards ({split} split); the shipped ones are unchanged:"]
    for shipped, new in proposals:
        target = Path(out) / f"proposed-{shipped.name}"
        if put is not None:  # staged: it lands with the report
            put(target.name).write_text(json.dumps(new, indent=2))
        else:
            _write_json(target, new)
        old = shipped.read_text().splitlines() if shipped.is_file() else []
        diff = list(difflib.unified_diff(old, json.dumps(new, indent=2).splitlines(), str(shipped), str(target),
                                         lineterm="", n=1))
        lines += diff or [f"  {target}: the same as {shipped}"]
        if diff:
            lines.append(f"  to ship it: cp {target} {shipped} (then commit; --method auto reads default_method)")
    return lines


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


def _plot_reliability(calibration: dict, out: Path, label: str, save_figure) -> Path:
    """The reliability curve of the confidence per camera kind: the hit rate within 15 deg against the mean
    confidence of each bin, the diagonal being a confidence that means what it says."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.5), dpi=120)
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="calibrated")
    for g, c in calibration.items():
        if not c.get("curve"):
            continue
        x = [b["confidence"] for b in c["curve"]]
        y = [b["hit_rate"] for b in c["curve"]]
        line, = ax.plot(x, y, lw=2.5 if g == "all" else 1, alpha=1.0 if g == "all" else 0.6,
                        label=f"{g} (n {c['n']}, Brier {c['brier']:.2f})")
        ax.scatter(x, y, s=[8 + 6 * b["n"] for b in c["curve"]], color=line.get_color(), zorder=3,
                   alpha=1.0 if g == "all" else 0.6)  # a dot's area: how many answers its bin holds
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("confidence (stated probability within 15 deg)")
    ax.set_ylabel("share of answers within 15 deg")
    ax.set_title(f"{label}: does the confidence mean what it says?\n(dot area: answers in the bin)", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    fig.subplots_adjust(left=0.09, right=0.66, bottom=0.12, top=0.88)
    return save_figure(fig, out)
