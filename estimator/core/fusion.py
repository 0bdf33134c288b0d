"""Fusion of the sun cues (the network, the visible sun, the glare, the sky fit, the cast shadows) and a
confidence that ranks errors (docs/cues.md).

Each cue is a log-likelihood over candidate sun directions (:class:`estimator.core.cues.Cue`), mixed with a
uniform outlier. The network's estimate (four-stage or end-to-end) counts as a von Mises-Fisher vote whose
width is calibrated on validation footage (the fusion card, ``assets/fusion.json``): the networks are
confident and wrong on skies unlike their training renders, so their vote is broad and a physical cue that
fires dominates. The summed log-likelihood is integrated on the sky fit's near-uniform grid plus a fine cap
around every sharp cue, and the fused sun is the mode of that posterior smoothed at ``ANSWER_KERNEL_DEG``
(:func:`smoothed_mode`).

``confidence`` is the posterior probability that the sun lies within ``CONFIDENCE_RADIUS_DEG`` of the fused
sun; ``expected_error_deg`` is the posterior's root mean square angle about it. ``uncertain`` is set when no
physical cue fired, when two fired cues disagree beyond their widths, or when the confidence is under
``UNCERTAIN_BELOW``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .cues import GRID_MIN_ELEVATION_DEG, GRID_N, Cue, candidate_directions, cap_directions, vmf_loglik
from .defaults import CROPS_PER_FRAME

NETWORK_SIGMA_DEG = {"four-stage": 40.0, "e2e": 30.0}  # defaults; the fusion card's calibrated widths win
# chance that a fired cue is wrong; a shadow is the artist's own measurement (its clicks' noise is in its width)
OUTLIER = {"network": 0.05, "visible_sun": 0.2, "glare": 0.3, "sky": 0.25, "cast_shadows": 0.2,
           "shadow": 0.01}
PHYSICAL_CUES = ("visible_sun", "glare", "sky", "cast_shadows")  # from the pixels; "shadow" is the user's
# the physical cues the fusion reads unless its card names others ("cues"): the cast shadows are evaluated on
# every validation run but not fused, since they did not hold beyond the park family (docs/cues.md)
FUSED_CUES = ("visible_sun", "glare", "sky")
CONFIDENCE_RADIUS_DEG = 15.0  # confidence: the posterior probability of the sun within this of the answer
UNCERTAIN_BELOW = 0.5  # confidence under which the answer is called uncertain
DISAGREE_SIGMAS = 3.0


@dataclass
class Fused:
    sun_world: np.ndarray
    expected_error_deg: float
    confidence: float
    uncertain: bool
    reasons: list[str]
    cues: list[Cue]
    raw_confidence: float = float("nan")  # the posterior's own probability, before the card's calibration map
    features: dict | None = None  # what the confidence's map read (confidence_features)


CAMERA_KINDS = ("static", "narrow", "moving", "wide")
NARROW_ARC_DEG = 35.0  # footage whose views all lie within this of each other sees one arc of the sky
WIDE_ARC_DEG = 120.0  # footage with two views this far apart sees the sky around it, not along one pan


def view_arc_deg(poses) -> float:
    """The largest angle between two frames' viewing directions (-Z camera), degrees."""
    f = np.stack([-np.asarray(R)[:, 2] for R in poses])
    return float(np.degrees(np.arccos(np.clip((f @ f.T).min(), -1.0, 1.0))))


def camera_kind(footage) -> str:
    """What the cues' calibration and the confidence's map are chosen for, on validation, per kind: ``static``
    (a locked-off camera: one view of the sky, repeated), ``narrow`` (a camera that moves but keeps looking
    one way, as a walk down a path does: its views within :data:`NARROW_ARC_DEG`), ``moving`` (a pan over one
    arc of the sky) or ``wide`` (views :data:`WIDE_ARC_DEG` or more apart: a turn on the spot, views around
    the sky). Pans and views around the sky shared one calibration until 2026-12-22, which stated 62 % for the
    pans' 54 % within 15 deg and 72 % for the wide views' 80 % (4-fold cross-validated on 712 validation
    pieces; 55 / 55 % and 78 / 79 % with a calibration of their own, at the same Brier score)."""
    from .cues import distinct_views

    if getattr(footage, "static", False) or distinct_views(footage.poses) == 1:
        return "static"
    arc = view_arc_deg(footage.poses)
    return "narrow" if arc < NARROW_ARC_DEG else "wide" if arc >= WIDE_ARC_DEG else "moving"


def cue_key(cue: Cue) -> str:
    """A cue's name in the calibration: ``network:<method>`` for a network's vote, else the cue's name."""
    return f"network:{cue.detail.get('method')}" if cue.name == "network" else cue.name


def calibrate_cue(cue: Cue, calibration: dict | None) -> Cue:
    """A fired cue as its calibration on validation footage says (the fusion card's ``cue_calibration`` of
    this camera kind, fitted by :func:`estimator.eval_fused.fit_cue_calibration`): never narrower than the
    widths its errors had there, and wrong as often as it was there. The cue's own likelihood keeps its shape
    (a sky fit that knows the elevation better than the azimuth stays so), tempered to the wider width; the
    chance of its being wrong goes into ``detail["outlier"]`` for :func:`robust_loglik`. A shadow, the user's
    own measurement, is never recalibrated."""
    c = (calibration or {}).get(cue_key(cue))
    if not c or not cue.fired or cue.loglik is None or cue.name == "shadow":
        return cue
    floor = float(c.get("sigma_deg", 0.0))
    detail = {**cue.detail, "outlier": float(c.get("outlier", OUTLIER.get(cue.name, 0.2)))}
    if cue.name == "network" and not detail.get("beside_shadow"):  # a network's vote has no width of its own
        return replace(cue, sigma_deg=floor, loglik=vmf_loglik(np.asarray(cue.sun_world), floor), detail=detail)
    if cue.sigma_deg >= floor:
        return replace(cue, detail=detail)
    widened = cue.tempered((floor / max(cue.sigma_deg, 0.1)) ** 2)
    return replace(widened, detail={**detail, "own_sigma_deg": detail.get("own_sigma_deg", float(cue.sigma_deg))})


def confidence_features(raw_conf: float, rms_deg: float, sun, active: list[Cue]) -> dict:
    """What the confidence's map reads (:func:`map_confidence`): the posterior's own log-odds of the sun within
    ``CONFIDENCE_RADIUS_DEG``, its root mean square width (log, per 10 deg), which physical cues fired, how
    far the network's vote lies from the answer (per 30 deg: a fusion that overrules its network is a bet), and
    how far each fired physical cue lies from it (``<cue>_gap``, per 30 deg; for the cast shadows' axis, the
    answer's azimuth from the axis; 0 where the cue did not fire). On the 504-piece validation pool of
    2026-12-18 a glare 30 deg or more from the sky fit's sun was within 15 deg of the truth once in 107 times,
    one within 10 deg of it 44 times in 48."""
    from .cast_shadows import axial_error_deg

    p = float(np.clip(raw_conf, 1e-4, 1 - 1e-4))
    by = {c.name: c for c in active}
    net = by.get("network")
    gaps = {}
    for n in PHYSICAL_CUES:
        c = by.get(n)
        if c is None:
            gaps[f"{n}_gap"] = 0.0
        elif c.sun_world is None:  # an axis of azimuths (the cast shadows)
            gaps[f"{n}_gap"] = axial_error_deg(c.detail["axis_azimuth_deg"], sun) / 30.0
        else:
            gaps[f"{n}_gap"] = _angle_deg(c.sun_world, sun) / 30.0
    return {"log_odds": float(np.log(p / (1 - p))), "log_rms": float(np.log(max(rms_deg, 0.5) / 10.0)),
            **{n: float(n in by) for n in PHYSICAL_CUES},
            "network_gap": _angle_deg(net.sun_world, sun) / 30.0 if net is not None else 0.0, **gaps}


def map_confidence(raw_conf: float, cmap: dict | None, features: dict | None = None) -> float:
    """The posterior's probability of the sun within ``CONFIDENCE_RADIUS_DEG`` through the card's map for this
    camera kind (``confidence_calibration``, fitted on validation footage by
    :func:`estimator.eval_fused.fit_confidence_map` so that the stated probability is the share of answers
    within the radius): ``sigmoid(b + sum of w[name] * features[name])`` over :func:`confidence_features`.
    Without a map, the posterior's own probability."""
    if not cmap:
        return raw_conf
    f = features if features is not None else {"log_odds": float(np.log(np.clip(raw_conf, 1e-4, 1 - 1e-4)
                                                                      / (1 - np.clip(raw_conf, 1e-4, 1 - 1e-4))))}
    z = float(cmap.get("b", 0.0)) + sum(float(w) * f.get(n, 0.0) for n, w in (cmap.get("w") or {}).items())
    return float(1.0 / (1.0 + np.exp(-z)))


KIND_FALLBACK = {"wide": "moving"}  # a card fitted before a kind was split off holds its parent's calibration


def cue_calibration_for(calibrations: dict | None, kind: str) -> dict | None:
    """The card's cue calibration of a camera kind, else (a card fitted before the kind existed) its parent's
    (:data:`KIND_FALLBACK`)."""
    calibrations = calibrations or {}
    return calibrations.get(kind) or calibrations.get(KIND_FALLBACK.get(kind, kind))


def confidence_map_for(maps: dict | None, kind: str) -> dict | None:
    """The card's confidence map of a camera kind, else its parent's (:data:`KIND_FALLBACK`), else the one
    fitted on every kind together (``all``)."""
    maps = maps or {}
    return maps.get(kind) or maps.get(KIND_FALLBACK.get(kind, kind)) or maps.get("all")


def robust_loglik(cue: Cue, dirs: np.ndarray) -> np.ndarray:
    """A cue's log-likelihood as a mixture with a uniform outlier: with probability ``OUTLIER[cue]`` (or the
    calibrated ``detail["outlier"]``) a cue is wrong and says nothing. The uniform level relative to the cue's
    peak is ``sigma^2 / 2`` (a von Mises-Fisher peak density against 1 / 4 pi). Two sharp cues that disagree
    then leave two modes, and the posterior's width (hence the confidence) says so, instead of a sharp answer
    between or at one of them."""
    ll = cue.loglik(dirs)
    eps = float(cue.detail.get("outlier", OUTLIER.get(cue.name, 0.2)))
    if cue.detail.get("axial"):  # a likelihood of the azimuth alone, as a ratio to a uniform one
        u = 1.0
    else:
        u = max(np.radians(cue.sigma_deg) ** 2 / 2, 1e-8)
    return np.logaddexp(np.log1p(-eps) + ll, np.log(eps * u))


def network_cue(sun_world, method: str, sigma_deg: float | None = None) -> Cue:
    s = float(sigma_deg if sigma_deg is not None else NETWORK_SIGMA_DEG.get(method, 40.0))
    v = np.asarray(sun_world, dtype=np.float64)
    return Cue("network", True, v, s, {"method": method}, vmf_loglik(v, s))


def _angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


def _support(active: list[Cue], n_grid: int):
    """Where the posterior is integrated: the near-uniform grid of the sky (the sky fit's own, so its
    likelihood there is already computed) plus a fine cap around every sharp cue's sun, since a peak of a few
    degrees falls between grid points. Returns (grid, its solid angles with the caps' share removed, caps,
    the caps' solid angles)."""
    grid = candidate_directions(n_grid, GRID_MIN_ELEVATION_DEG)
    w_grid = np.full(len(grid), 2 * np.pi * (1 - np.sin(np.radians(GRID_MIN_ELEVATION_DEG))) / len(grid))
    sharp = [
        (c.sun_world, max(4.0 * c.sigma_deg, 5.0))
        for c in active
        if c.sun_world is not None and c.sigma_deg <= 12.0
    ]
    if not sharp:
        return grid, w_grid, np.zeros((0, 3)), np.zeros(0)
    caps = np.concatenate([cap_directions(v, r, 100) for v, r in sharp])
    w_caps = np.concatenate([np.full(100, 2 * np.pi * (1 - np.cos(np.radians(r))) / 100) for _, r in sharp])
    covered = sum((caps @ v >= np.cos(np.radians(r))).astype(float) for v, r in sharp)
    w_caps = w_caps / np.maximum(covered, 1)  # overlapping caps share their solid angle
    inside = np.zeros(len(grid), bool)
    for v, r in sharp:
        inside |= grid @ v >= np.cos(np.radians(r))
    return grid, np.where(inside, 0.0, w_grid), caps, w_caps


ANSWER_KERNEL_DEG = 10.0  # the answer: the posterior's mode smoothed by a von Mises-Fisher kernel this wide


def smoothed_mode(candidates: np.ndarray, dirs: np.ndarray, p: np.ndarray,
                  kernel_deg: float = ANSWER_KERNEL_DEG, loglik=None) -> np.ndarray:
    """The fused answer: the direction (of ``candidates``, then refined on a 3 deg cap about the best) where
    the posterior ``p`` over ``dirs`` (probabilities, summing to 1) is densest once smoothed by a von Mises-Fisher
    kernel of ``kernel_deg``. A sharp peak (a sun in view) stays where it is; a thin spike beside a broad
    hump that holds more of the probability no longer takes the answer from it, as it did when the answer was
    the raw maximum. On the validation panoramas the card had not seen (98000+, 100000+; 288 pans, plates and
    random views) against that maximum, with ``loglik`` as :func:`fuse` gives it: the confidence's Brier score
    0.162 -> 0.156 with the card as it was, mean error 23.1 -> 22.8 deg, median 11.4 -> 11.4, within 15 deg
    58.3 -> 58.0 %, the 106 with the sun in view 5.0 -> 4.6 deg (the smoothed pick alone: 0.153, 22.8, 59.0 %,
    4.8, but up to 1.5 deg off a sun in view beside a sky fit); a kernel of 7.5 deg did a little less, and the
    point most likely within 15 deg (a flat-topped score: it moved answers off a sun in view, 5.0 -> 7.9 deg)
    more for the Brier score and worse elsewhere (docs/eval/fusion-variants-2026-12-22/report.txt)."""
    kappa = 1.0 / np.radians(kernel_deg) ** 2

    def density(c):
        return np.exp(kappa * (np.clip(c @ dirs.T, -1.0, 1.0) - 1.0)) @ p

    coarse = candidates[int(np.argmax(density(candidates)))]
    fine = cap_directions(coarse, 3.0, 60)
    # the smoothed mode picks the neighbourhood; the likelihood, where given, the point in it: the samples of
    # ``p`` carry the solid angles of overlapping caps, so a sparse sample beside a sharp peak (a sun in view
    # under a sky fit's wide cap) would pull the smoothed pick up to 1.5 deg off the peak
    return fine[int(np.argmax(density(fine) if loglik is None else loglik(fine)))]


def fuse(cues: list[Cue], n_grid: int = GRID_N, calibration: dict | None = None,
         confidence_map: dict | None = None) -> Fused:
    """Fused sun, confidence and ``uncertain`` from cues (at least one must have fired). ``calibration`` and
    ``confidence_map``: the fusion card's, for this camera kind (:func:`calibrate_cue`, :func:`map_confidence`).
    The cues given are left as they are: ``Fused.cues`` holds copies, calibrated, with their ``weight`` set."""
    cues = [calibrate_cue(c, calibration) for c in cues]
    active = [c for c in cues if c.fired and c.loglik is not None]
    if not active:
        raise ValueError("fuse: no cue fired")

    def total(dirs):
        return sum(robust_loglik(c, dirs) for c in active)

    grid, w_grid, caps, w_caps = _support(active, n_grid)
    dirs = np.concatenate([grid, caps])
    area = np.concatenate([w_grid, w_caps])
    ll = np.concatenate([total(grid), total(caps)]) if len(caps) else total(grid)
    p = np.exp(ll - ll.max()) * area
    p /= p.sum()
    best = smoothed_mode(dirs[area > 0], dirs, p, loglik=total)
    ang = np.arccos(np.clip(dirs @ best, -1, 1))
    rms = float(np.degrees(np.sqrt(np.sum(p * ang**2))))
    raw_conf = float(np.sum(p[ang <= np.radians(CONFIDENCE_RADIUS_DEG)]))
    features = confidence_features(raw_conf, rms, best, active)
    # the map was fitted on footage without clicked shadows: beside one, the posterior says what it knows
    shadowed = any(c.name == "shadow" for c in active)
    conf = raw_conf if shadowed else map_confidence(raw_conf, confidence_map, features)
    # each cue's weight: its share of the precision at the fused sun
    prec = np.array([1.0 / max(c.sigma_deg, 0.5) ** 2 for c in active])
    weights = {id(c): float(w) for c, w in zip(active, prec / prec.sum())}
    reasons = []
    physical = [c for c in active if c.name != "network" and c.sun_world is not None]
    if not physical:  # an axis of azimuths (the cast shadows) leaves the elevation to the network
        reasons.append("no physical cue fired (no sun in view, no readable sky)")
    for a_i in range(len(active)):
        for b_i in range(a_i + 1, len(active)):
            a, b = active[a_i], active[b_i]
            if a.sun_world is None or b.sun_world is None:
                reasons.extend(_axis_disagreement(a, b))
                continue
            sa, sb = (c.detail.get("own_sigma_deg", c.sigma_deg) for c in (a, b))  # widths before any widening
            lim = DISAGREE_SIGMAS * float(np.hypot(sa, sb))
            if _angle_deg(a.sun_world, b.sun_world) > max(lim, 15.0) and min(sa, sb) < 30:
                reasons.append(
                    f"the {a.name} and {b.name} cues disagree by "
                    f"{_angle_deg(a.sun_world, b.sun_world):.0f} deg"
                )
    for c in active:  # a cue's own inner disagreement (several shadows that do not agree)
        reasons.extend(c.detail.get("disagreements") or [])
    if conf < UNCERTAIN_BELOW:
        reasons.append(
            f"the cues leave the sun uncertain (only {100 * conf:.0f} % probability of being within "
            f"{CONFIDENCE_RADIUS_DEG:.0f} deg)"
        )
    weighted = [replace(c, weight=weights.get(id(c), 0.0)) for c in cues]
    return Fused(best, rms, conf, bool(reasons), reasons, weighted, raw_conf, features)


def _axis_disagreement(a: Cue, b: Cue) -> list[str]:
    """Where one of two cues is an axis of azimuths (the cast shadows) and the other a sun below 70 deg: their
    disagreement in azimuth, as :func:`fuse` words the others'."""
    axis, other = (a, b) if a.sun_world is None else (b, a)
    high = other.sun_world is not None and other.sun_world[2] > np.sin(np.radians(70.0))
    if other.sun_world is None or "axis_azimuth_deg" not in axis.detail or high:
        return []
    from .cast_shadows import axial_error_deg

    off = axial_error_deg(axis.detail["axis_azimuth_deg"], other.sun_world)
    sa, sb = (c.detail.get("own_sigma_deg", c.sigma_deg) for c in (axis, other))
    if off > max(DISAGREE_SIGMAS * float(np.hypot(sa, sb)), 15.0) and min(sa, sb) < 30:
        return [f"the {other.name} cue's azimuth lies {off:.0f} deg off the {axis.name} cue's axis"]
    return []


def cue_poses(footage) -> tuple[list[np.ndarray], np.ndarray]:
    """(poses the cues read the frames with, R_fusion_from_world). A static camera without poses is taken to
    be level (its up is world +Z) or tilted as its sky requires (:func:`assumed_level_pose`), so that the
    horizon and the zenith, which the cues need, are known; the fused sun is brought back to the footage's
    world frame (the first frame's camera frame). (Poses estimated from the footage arrive leveled already:
    :func:`estimator.footage.load_footage`.)"""
    if poses_assumed(footage):
        L = assumed_level_pose(footage)
        return [L for _ in footage.poses], L
    return list(footage.poses), np.eye(3)


def assumed_level_pose(footage) -> np.ndarray:
    """The pose a static camera without poses is read through: level (:func:`estimator.core.cues.level_pose`),
    tilted by the least angle that puts its sky above the horizon (:func:`estimator.core.horizon.refine_vertical`):
    a plate pitched up at a high sun shows sky down to its bottom edge, which a level camera would see below
    the horizon, and the sky fit would read its gradient at the wrong elevations. On the 96 plates of the
    validation panoramas 71000+ and 98000+ (with the lone-disc rule of :func:`estimator.core.cues.detect_sun_blob`
    in both runs): fused median 17.3 -> 16.7 deg, mean 29.2 -> 27.9, within 15 deg 39 -> 42 %."""
    from .cues import level_pose
    from .horizon import leveling_rotation, refine_vertical, sky_directions

    cached = getattr(footage, "_assumed_level_pose", None)
    if cached is not None:
        return cached
    L = level_pose()
    frames = list(getattr(footage, "frames", None) or [])[:1]  # a static camera's frames are one view
    if frames:
        up, _ = refine_vertical(sky_directions(frames, [L], footage.hfovs[:1]), np.array([0.0, 0.0, 1.0]))
        L = leveling_rotation(up) @ L
    try:  # read once per footage: the cues, the fusion, the shadows and the command all ask
        footage._assumed_level_pose = L
    except AttributeError:
        pass
    return L


def poses_assumed(footage) -> bool:
    """Whether the cues read a footage through an assumed pose (:func:`cue_poses`: a static camera without
    poses, taken to be level), so that where its horizon lies is a guess."""
    return bool(getattr(footage, "static", False) and all(np.allclose(R, np.eye(3)) for R in footage.poses))


def physical_cues(footage, seed: int = 0, sky_temperature: float = 1.0, shadow_suns=None,
                  names=FUSED_CUES) -> list[Cue]:
    """The physical cues ``names`` (of :data:`PHYSICAL_CUES`: the visible sun, the glare, the sky, the cast
    shadows) of a footage, in the fusion frame of :func:`cue_poses`; the sky likelihood widened by
    ``sky_temperature`` (:meth:`estimator.core.cues.Cue.tempered`). ``shadow_suns``
    (:class:`estimator.core.shadow.ShadowSun`, read in that frame from the user's clicks) add the ``shadow``
    cue, beside which the other cues are widened (:func:`under_shadow`)."""
    from .cast_shadows import cast_shadow_cue
    from .cues import gather_sky, glare_cue, sky_cue, visible_sun_cue

    poses, _ = cue_poses(footage)
    fo, cues = footage, []
    if "visible_sun" in names:
        cues.append(visible_sun_cue(fo.frames, poses, fo.hfovs, poses_assumed=poses_assumed(fo),
                                    one_view=bool(getattr(fo, "static", False))))
    if "glare" in names or "sky" in names:
        samples = gather_sky(fo.frames, poses, fo.hfovs, seed=seed)
        if "glare" in names:
            cues.append(glare_cue(samples))
        if "sky" in names:
            sky = sky_cue(fo.frames, poses, fo.hfovs, seed=seed, samples=samples)
            cues.append(sky.tempered(sky_temperature))
    if "cast_shadows" in names:
        from .inference import shadow_edge_classifier

        cues.append(cast_shadow_cue(fo.frames, poses, fo.hfovs, shadow_edge_classifier()))
    if shadow_suns:
        from .shadow import shadow_cue

        shadow = shadow_cue(shadow_suns)
        cues = [under_shadow(c, shadow) for c in cues] + [shadow]
    return cues


SHADOW_PRIORITY = 4.0  # beside a clicked shadow, every other cue's width is at least this many times its own
SHADOW_FULL_PRIORITY_DEG = 4.5  # up to this width, a clicked shadow takes its full priority; wider, it tapers
SHADOW_SHARP_DEG = 9.0  # a clicked shadow this wide or wider (coarse clicks, a short shadow in a small frame)
# is one cue among the others: the rule above would let the least certain cue outvote a sun in view


def shadow_priority_width(shadow_sigma_deg: float) -> float:
    """The least width a pixel cue takes beside a clicked shadow this wide (:func:`under_shadow`):
    ``SHADOW_PRIORITY`` times the shadow's width up to ``SHADOW_FULL_PRIORITY_DEG``, then tapering to nothing
    at ``SHADOW_SHARP_DEG``, so that a shadow's priority fades as it widens instead of ending at a cliff (an
    8 deg shadow once widened a 2 deg sun in view to 32 deg, and outvoted it; an 11 deg one left it as it
    was). An exact click's shadow (3-4.5 deg) keeps its full priority; an 8 deg one widens a sharper cue to
    7 deg, about its own width."""
    s = float(shadow_sigma_deg)
    taper = np.clip((SHADOW_SHARP_DEG - s) / (SHADOW_SHARP_DEG - SHADOW_FULL_PRIORITY_DEG), 0.0, 1.0)
    return float(SHADOW_PRIORITY * s * taper)


def under_shadow(cue: Cue, shadow: Cue) -> Cue:
    """A cue read from pixels (the network, the visible sun, the glare, the sky) beside a clicked shadow: a
    von Mises-Fisher vote about its own sun, at least ``SHADOW_PRIORITY`` times as wide as a sharp shadow, so
    it counts at most a sixteenth as much and the fused answer stays the shadow's, while its disagreement is
    still reported. The shadow is the artist's own measurement; the pixel cues' widths do not hold on every
    real sky (a sky fit that explains the pixels weakly, sky gaps among leaves taken for the sun), and a sky
    fit's likelihood can be steeper away from its peak than its width says: on rendered pole plates, exact
    clicks were pulled 5.5 deg by the cues as they were, 2.4 deg with this rule at twice the shadow's width. A
    wider shadow's priority tapers (:func:`shadow_priority_width`); from ``SHADOW_SHARP_DEG`` on, it leaves
    the cue as it is."""
    least = shadow_priority_width(shadow.sigma_deg)
    if not cue.fired or cue.loglik is None or least <= 0.0:
        return cue
    sigma = max(cue.sigma_deg, least)  # marked even where not widened: the calibration then keeps this width
    if cue.sun_world is None:  # an axis of azimuths (the cast shadows): the same likelihood, widened
        widened = cue.tempered((sigma / max(cue.sigma_deg, 0.1)) ** 2)
        return replace(widened, detail={**cue.detail, "beside_shadow": True,
                                        "own_sigma_deg": float(cue.sigma_deg)})
    return replace(cue, sigma_deg=sigma, loglik=vmf_loglik(np.asarray(cue.sun_world), sigma),
                   detail={**cue.detail, "beside_shadow": True, "own_sigma_deg": float(cue.sigma_deg)})


def apply_cues(result, footage, seed: int = 0, network_sigma_deg: float | None = None, cues=None,
               calibration: dict | None = None, confidence_map: dict | None = None):
    """Fuse a network's :class:`estimator.core.four_stage.SequenceResult` with the physical cues (``cues`` from
    :func:`physical_cues`, computed here when not given); returns a new result, the network's sun replaced by
    the fused one and ``confidence``, ``uncertain`` and ``cues`` filled in. Neither ``result`` nor ``cues``
    is changed, so the same network result and cues can be fused again (the calibration does, per setting)."""
    import time

    from .geometry import elevation_azimuth

    t0 = time.perf_counter()
    _, R_f = cue_poses(footage)
    cues = physical_cues(footage, seed) if cues is None else cues
    t1 = time.perf_counter()
    net = network_cue(R_f @ np.asarray(result.sun_world), result.method, network_sigma_deg)
    shadow = next((c for c in cues if c.name == "shadow"), None)
    if shadow is not None:  # the network, too, reads pixels: beside a clicked shadow it is a check
        net = under_shadow(net, shadow)
    fused = fuse([net, *cues], calibration=calibration, confidence_map=confidence_map)
    sun = R_f.T @ fused.sun_world
    world_cues = [c.turned(R_f.T) for c in fused.cues]  # every cue reported in the footage's world frame
    el, az = elevation_azimuth(sun)
    return replace(
        result, sun_world=sun, elevation_deg=float(el), azimuth_deg=float(az), confidence=fused.confidence,
        uncertain=fused.uncertain, uncertain_reasons=fused.reasons, cues=world_cues,
        expected_error_deg=fused.expected_error_deg, network_method=result.method, method="fused",
        raw_confidence=fused.raw_confidence, camera_kind=camera_kind(footage), confidence_features=fused.features,
        timings={**result.timings, "cues_s": t1 - t0, "fusion_s": time.perf_counter() - t1})


def card_cues(card: dict) -> tuple[str, ...]:
    """The physical cues a fusion card fuses (its ``cues``, a list of :data:`PHYSICAL_CUES`; an empty list:
    the network alone), :data:`FUSED_CUES` where it names none."""
    cues = card.get("cues", FUSED_CUES)
    if not isinstance(cues, (list, tuple)) or any(c not in PHYSICAL_CUES for c in cues):
        from .errors import ModelError

        raise ModelError(f"the fusion card's cues: {cues!r} is not a list of {', '.join(PHYSICAL_CUES)}")
    return tuple(cues)


def fusion_settings() -> dict:
    """The fusion's calibration from its card (``estimator/assets/fusion.json``), or the built-in defaults."""
    from .inference import fusion_card

    card = fusion_card()
    sig = {**NETWORK_SIGMA_DEG, **(card.get("network_sigma_deg") or {})}
    return {
        "network": card.get("network", "e2e"),
        "network_sigma_deg": sig,
        "sky_temperature": float(card.get("sky_temperature", 1.0)),
        "cue_calibration": card.get("cue_calibration") or {},
        "confidence_calibration": card.get("confidence_calibration") or {},
        "cues": card_cues(card),
        "card": card,
    }


def plan_method(method: str, model_kind: str | None = None, network: str | None = None) -> tuple[str, bool]:
    """(network method, fused?) for ``--method`` (four-stage, e2e, fused or auto), the kind of a ``--model``
    file (``e2e`` or ``four-stage``, from :func:`estimator.core.inference.model_method`; None for the shipped
    models) and ``--network``: ``auto`` takes the model file's kind or reads the shipped cards; ``fused``
    takes its network from ``--network``, else the model file's kind, else the fusion card."""
    from .errors import InputError
    from .inference import auto_method

    if method == "auto":
        method = model_kind or auto_method()
    if method == "fused":
        return network or model_kind or fusion_settings()["network"], True
    if method not in ("four-stage", "e2e"):
        raise InputError(f"--method: unknown method {method!r}")
    if network:
        raise InputError("--network: only with --method fused (or auto where that picks fused)")
    return method, False


def run_estimate(footage, network: str, model, fused: bool, seed: int = 0, crops: int | None = None, progress=None,
                 shadows=None, click_px: float | None = None):
    """The one estimate that the CLI and the add-on run: the network's sequence estimate, then (fused) the
    physical cues and their fusion. ``progress(done, total)`` is called per frame (four-stage) or once.
    ``shadows`` (clicked shadows, :class:`estimator.core.shadow.ShadowSpec`) need ``fused``."""
    if shadows and not fused:
        from .errors import InputError

        raise InputError("--shadow: a shadow is a cue of the fused estimate; use --method fused or auto")
    suns = None
    if shadows:  # read (and refuse bad clicks) before the network runs
        from .shadow import DEFAULT_CLICK_PX, footage_shadows

        suns = footage_shadows(footage, shadows, cue_poses(footage)[0],
                               DEFAULT_CLICK_PX if click_px is None else click_px)
    from .e2e import estimate_sequence_e2e
    from .four_stage import estimate_sequence

    if network == "e2e":
        res = estimate_sequence_e2e(footage, model, seed)
        if progress:
            progress(1, 1)
    else:
        res = estimate_sequence(footage, model, crops or CROPS_PER_FRAME, seed, progress)
    if fused:
        settings = fusion_settings()
        cues = physical_cues(footage, seed, settings["sky_temperature"], suns, settings["cues"])
        kind = camera_kind(footage)
        res = apply_cues(res, footage, seed, settings["network_sigma_deg"].get(network), cues,
                         cue_calibration_for(settings["cue_calibration"], kind),
                         confidence_map_for(settings["confidence_calibration"], kind))
    return res


def describe_cues(res) -> list[str]:
    """The fused result in words: each cue, the confidence, and why it is uncertain (CLI and add-on)."""
    lines = []
    for c in res.cues:
        if c.fired:
            axis = c.detail.get("axis_azimuth_deg")
            lines.append(f"  cue {c.name}: fired, weight {c.weight:.2f}, about {c.sigma_deg:.0f} deg"
                         + (f" (shadows on the ground run along azimuth {axis:.0f} / {axis + 180:.0f} deg)"
                            if axis is not None else ""))
            for i, s in enumerate(c.detail.get("shadows") or []):
                lines.append(f"    shadow {i + 1} on {s['frame']}: elevation {s['elevation_deg']:.1f} +- "
                             f"{s['elevation_sigma_deg']:.1f} deg, azimuth {s['azimuth_deg']:.1f} +- "
                             f"{s['azimuth_sigma_deg']:.1f} deg")
        else:
            lines.append(
                f"  cue {c.name}: did not fire"
                + (f" ({c.detail['reason']})" if c.detail.get("reason") else "")
            )
    verdict = "UNCERTAIN: " + "; ".join(res.uncertain_reasons) if res.uncertain else "the cues agree"
    lines.append(
        f"confidence {res.confidence:.2f} (the probability that the sun is within "
        f"{CONFIDENCE_RADIUS_DEG:.0f} deg of this answer); {verdict}"
    )
    return lines
