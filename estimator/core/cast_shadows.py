"""The cast-shadows cue: the sun's azimuth, up to its opposite, read from the edges of the shadows on the
ground (after Lalonde, Efros and Narasimhan, "Estimating the natural illumination conditions from a single
outdoor image", IJCV 2012). The scene cue that carries the azimuth when neither the sun nor much sky is in
view.

The shadow that a vertical edge (a trunk, a pole, a person, a wall's corner) casts on level ground runs along
the sun's azimuth; under a sun that is not high, such long shadows dominate the shadow boundaries on the
ground. Every strong edge of log luminance below the horizon is a candidate (:func:`edge_candidates`); the
edge classifier (:func:`shadow_probability`, a small perceptron learned from datagen's shading and normal
passes: ``estimator/shadow_edges.py``) keeps those it believes to be a shadow's boundary, not an albedo edge (a
kerb, a path) or an outline. Without its card, a colour rule decides: the dark side bluer (a shadow is lit by
the sky alone), the gradient of log luminance pointing against that of log(blue / red). Each edge kept is
projected with its tangent (from the structure tensor) onto the ground plane through the pose and the field of
view, and the tangents' orientations on the ground, doubled (an axis, not a direction), are averaged with the
gradient magnitude (times the classifier's probability) as the weight. The mean resultant length says
how much one orientation dominates: under a high sun the shadows are short blobs, every orientation is seen,
and the cue does not fire.

Its likelihood is a von Mises distribution of twice the azimuth difference, looser for a higher sun (a density
of the azimuth given the elevation): it leaves the elevation, bar a slight lean toward lower suns, and which
of the two opposite azimuths, to the other cues. A static camera without poses is read as level
(:func:`estimator.core.fusion.cue_poses`); its pitch error turns the ground's orientations a little. Pure
numpy; the thresholds were chosen on the validation footage (docs/cues.md). A wall's or a roof's shadow runs
along the wall, not toward the sun: in streets the axis is often wrong, and the fusion's calibration across
scene families says so.
"""

from __future__ import annotations

import numpy as np

from .crops import srgb_decode_u8
from .cues import Cue, frame_directions
from .geometry import pixel_direction_camera
from .morphology import box_mean3

EDGE_MIN_GRADIENT = 0.3  # |grad log luminance| per pixel at the working width: a shadow's edge, not texture
EDGE_MIN_BLUE = 0.6  # cosine between -grad log luminance and grad log(blue / red): the dark side is bluer
GROUND_BELOW_DEG = 5.0  # ground pixels lie at least this far below the horizon (nearer foreshorten badly)
MIN_EDGES = 200  # shadow-edge pixels, over all frames at the working width, for the cue to fire
MIN_RESULTANT = 0.2  # the orientations' mean resultant length below which no orientation dominates
WIDTH_AT_FULL_RESULTANT_DEG = 4.5  # the cue's own width is this over the resultant length (validation)
MAX_WIDTH_DEG = 40.0
ELEVATION_FADE = 2.0  # the concentration falls as cos(elevation) to this power: a higher sun, shorter shadows


def axial_kappa(sigma_deg: float) -> float:
    """Concentration of the von Mises distribution of twice the azimuth difference for an azimuth width
    ``sigma_deg``: the doubled angle's variance ``1 / kappa`` is four times the azimuth's."""
    return 1.0 / (4.0 * np.radians(max(sigma_deg, 0.1)) ** 2)


def axial_loglik(axis_azimuth_rad: float, sigma_deg: float):
    """Log-likelihood of candidate suns ``dirs (N, 3)`` by their azimuth only, as a ratio to a uniform azimuth
    (so a uniform outlier's level is 1 in :func:`estimator.core.fusion.robust_loglik`): a von Mises
    distribution of twice their azimuth's difference from the shadows' axis, whose concentration falls as
    ``cos(elevation) ** ELEVATION_FADE`` (a higher sun casts shorter shadows), normalised at every elevation
    (a density of the azimuth given the elevation: a sharp axis is a little likelier under a lower sun)."""
    from scipy.special import i0e

    k = axial_kappa(sigma_deg)

    def f(dirs):
        d = np.asarray(dirs, dtype=np.float64)
        az = np.arctan2(d[:, 0], d[:, 1])
        k_e = k * (d[:, 0] ** 2 + d[:, 1] ** 2) ** (ELEVATION_FADE / 2.0)
        return k_e * (np.cos(2.0 * (az - axis_azimuth_rad)) - 1.0) - np.log(i0e(k_e))

    return f


def axial_error_deg(axis_azimuth_deg: float, sun) -> float:
    """How far a sun's azimuth lies from an axis of azimuths (0 to 90 deg: an axis has two ends)."""
    az = np.degrees(np.arctan2(sun[0], sun[1]))
    return float(abs((axis_azimuth_deg - az + 90.0) % 180.0 - 90.0))


PATCH_ACROSS = tuple(range(-4, 5))  # the oriented patch: pixels along the gradient (toward the lit side) ...
PATCH_ALONG = (-2, 0, 2)  # ... and along the edge
EDGE_FEATURES = (
    "step", "step_r_b", "step_g_b", "step_r_g", "dark_b_r", "dark_g_r", "lit_b_r", "lit_g_r", "dark_level",
    "gradient", "bluer", "texture_ratio", "texture", "coherence", "depression", "image_angle", "radial",
    *(f"patch_{a}_{b}_{ch}" for a in PATCH_ACROSS for b in PATCH_ALONG for ch in "rgb"),
)  # what the edge classifier (:func:`shadow_probability`) reads of each candidate edge pixel: summaries of the
# two sides, and the log colour of a patch turned to the edge (relative to its mean), as a small network sees it
SIDE_PX = 2.0  # the two sides of an edge are read this far from it along the gradient, in working-width pixels
N_SUMMARY = 17  # the summaries before the patch


def bilinear(img: np.ndarray, y: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``img (H, W[, C])`` at real pixel coordinates (row ``y``, column ``x``), clamped to the frame."""
    h, w = img.shape[:2]
    y = np.clip(y, 0.0, h - 1.0)
    x = np.clip(x, 0.0, w - 1.0)
    y0, x0 = np.minimum(np.floor(y).astype(int), h - 2), np.minimum(np.floor(x).astype(int), w - 2)
    fy, fx = y - y0, x - x0
    if img.ndim == 3:
        fy, fx = fy[:, None], fx[:, None]
    return ((1 - fy) * ((1 - fx) * img[y0, x0] + fx * img[y0, x0 + 1])
            + fy * ((1 - fx) * img[y0 + 1, x0] + fx * img[y0 + 1, x0 + 1]))


def edge_candidates(frame_u8: np.ndarray, hfov_deg: float, R_world_from_camera, features: bool = True) -> dict:
    """Every strong edge pixel of one frame at least ``GROUND_BELOW_DEG`` below the horizon: its position
    (``v``, ``u``), unit gradient of log luminance (``ny``, ``nx``, toward the brighter side), orientation on the
    ground (``psi``, radians clockwise from north, modulo pi; NaN where the edge's tangent leaves the ground),
    gradient magnitude (``g``), the rule's test (``rule``: the dark side bluer) and, with ``features``, the
    classifier's features (``features``, (N, len(EDGE_FEATURES))); the colour rule needs none of them."""
    lin = srgb_decode_u8(frame_u8[..., :3]) + 1e-4
    log_rgb = np.log(lin)
    log_l = np.log(lin @ np.array([0.2126, 0.7152, 0.0722]))
    blue = log_rgb[..., 2] - log_rgb[..., 0]
    gy, gx = np.gradient(log_l)
    by, bx = np.gradient(blue)
    g = np.hypot(gx, gy)
    bluer = -(gx * bx + gy * by) / (g * np.hypot(bx, by) + 1e-9)
    dirs = frame_directions(frame_u8.shape[:2], hfov_deg, R_world_from_camera)
    below = dirs[..., 2] < -np.sin(np.radians(GROUND_BELOW_DEG))
    m = below & (g > EDGE_MIN_GRADIENT)
    vv, uu = np.nonzero(m)
    n = vv.size
    out = {"v": vv, "u": uu, "g": g[m], "rule": bluer[m] > EDGE_MIN_BLUE,
           "features": np.zeros((n, len(EDGE_FEATURES))), "psi": np.zeros(n), "ny": gy[m] / g[m] if n else vv * 0.0,
           "nx": gx[m] / g[m] if n else vv * 0.0}
    if n == 0:
        return out
    # the edge's orientation from the structure tensor over 3 x 3 pixels, not from one pixel's gradient, whose
    # direction on a pixel staircase snaps to the image axes (and would pull every shadow across the view)
    jxx, jxy, jyy = (box_mean3(a)[m] for a in (gx * gx, gx * gy, gy * gy))
    theta = 0.5 * np.arctan2(2.0 * jxy, jxx - jyy)  # the gradient's axis
    tu, tv = -np.sin(theta), np.cos(theta)  # the edge's tangent: across the gradient
    h, w = frame_u8.shape[:2]
    R = np.asarray(R_world_from_camera, dtype=np.float64)
    d0 = pixel_direction_camera(uu + 0.5, vv + 0.5, w, h, hfov_deg) @ R.T
    d1 = pixel_direction_camera(uu + 0.5 + tu, vv + 0.5 + tv, w, h, hfov_deg) @ R.T
    ok = d1[:, 2] < -1e-3  # the tangent's end is on the ground too
    step = np.where(ok[:, None], d1 / np.maximum(-d1[:, 2:3], 1e-3) - d0 / -d0[:, 2:3], np.nan)
    psi = np.arctan2(step[:, 0], step[:, 1])
    out["psi"] = psi
    if not features:
        return out
    # the two sides along the gradient: lit (+) and dark (-)
    ny, nx = out["ny"], out["nx"]
    lit = bilinear(log_rgb, vv + SIDE_PX * ny, uu + SIDE_PX * nx)
    dark = bilinear(log_rgb, vv - SIDE_PX * ny, uu - SIDE_PX * nx)
    lum_w = np.array([0.2126, 0.7152, 0.0722])
    mean_l = box_mean3(log_l)
    var_l = np.maximum(box_mean3(log_l ** 2) - mean_l ** 2, 0.0) + 1e-4
    var_lit = bilinear(var_l, vv + 2 * SIDE_PX * ny, uu + 2 * SIDE_PX * nx)
    var_dark = bilinear(var_l, vv - 2 * SIDE_PX * ny, uu - 2 * SIDE_PX * nx)
    d_l = bilinear(log_l, vv + SIDE_PX * ny, uu + SIDE_PX * nx) - bilinear(log_l, vv - SIDE_PX * ny, uu - SIDE_PX * nx)
    dd = lit - dark
    ground_level = float(np.median(log_l[below]))
    coherence = np.sqrt((jxx - jyy) ** 2 + 4 * jxy ** 2) / (jxx + jyy + 1e-12)
    radial = np.arctan2(d0[:, 0], d0[:, 1])  # the ground's direction from the camera to the pixel
    f = out["features"]
    f[:, 0] = d_l
    f[:, 1], f[:, 2], f[:, 3] = dd[:, 0] - dd[:, 2], dd[:, 1] - dd[:, 2], dd[:, 0] - dd[:, 1]
    f[:, 4], f[:, 5] = dark[:, 2] - dark[:, 0], dark[:, 1] - dark[:, 0]
    f[:, 6], f[:, 7] = lit[:, 2] - lit[:, 0], lit[:, 1] - lit[:, 0]
    f[:, 8] = dark @ lum_w - ground_level
    f[:, 9] = g[m]
    f[:, 10] = bluer[m]
    f[:, 11] = np.log(var_lit / var_dark)
    f[:, 12] = np.log(var_lit + var_dark)
    f[:, 13] = coherence
    f[:, 14] = -d0[:, 2]
    f[:, 15] = np.abs(ny)
    f[:, 16] = np.where(ok, np.abs(np.cos(psi - radial)), 1.0)
    a, b = (np.array([[a, b] for a in PATCH_ACROSS for b in PATCH_ALONG], dtype=np.float64).T[:, None, :])
    patch = bilinear(log_rgb, (vv[:, None] + a * ny[:, None] + b * nx[:, None]).ravel(),
                     (uu[:, None] + a * nx[:, None] - b * ny[:, None]).ravel()).reshape(n, -1, 3)  # (N, 27, 3)
    f[:, N_SUMMARY:] = (patch - patch.mean(axis=(1, 2), keepdims=True)).reshape(n, -1)
    return out


def shadow_probability(features: np.ndarray, classifier: dict) -> np.ndarray:
    """The edge classifier's probability that each candidate edge (rows of :func:`edge_candidates`'s
    ``features``) is a shadow's boundary on the ground: a small multilayer perceptron (ReLU hidden layers, a
    logistic output) on the standardised features, its weights from the classifier card
    (``estimator/assets/shadow_edges.json``, fitted by ``sunlit`` recipe ``make shadow-edges``)."""
    names = classifier["features"]
    idx = [EDGE_FEATURES.index(k) for k in names]
    x = (features[:, idx] - np.asarray(classifier["mean"])) / np.asarray(classifier["scale"])
    layers = classifier["layers"]
    for i, layer in enumerate(layers):
        x = x @ np.asarray(layer["W"]) + np.asarray(layer["b"])
        if i < len(layers) - 1:
            x = np.maximum(x, 0.0)
    return 1.0 / (1.0 + np.exp(-np.clip(x[:, 0], -30, 30)))


def shadow_edges(frame_u8: np.ndarray, hfov_deg: float, R_world_from_camera,
                 classifier: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(orientation on the ground in radians, clockwise from north, modulo pi; weight) of every shadow-edge
    pixel of one frame below the horizon: by the rule (the dark side bluer; weight: the gradient), or with a
    ``classifier`` card, every edge the classifier believes at least ``threshold`` (weight: the gradient
    times the probability)."""
    c = edge_candidates(frame_u8, hfov_deg, R_world_from_camera, features=classifier is not None)
    ok = ~np.isnan(c["psi"])
    if classifier is None:
        keep = ok & c["rule"]
        return c["psi"][keep], c["g"][keep]
    if not ok.any():
        return np.zeros(0), np.zeros(0)
    p = shadow_probability(c["features"][ok], classifier)
    keep = p >= float(classifier.get("threshold", 0.5))
    return c["psi"][ok][keep], (c["g"][ok] * p)[keep]


def cast_shadow_cue(frames, poses, hfovs, classifier: dict | None = None) -> Cue:
    """The cast-shadows cue of a footage in the frame of ``poses`` (see the module docstring); ``classifier``:
    the edge classifier's card (:func:`shadow_edges`), or None for the rule."""
    psi, wt = [], []
    for f, R, hf in zip(frames, poses, hfovs):
        p, w = shadow_edges(f, hf, R, classifier)
        psi.append(p)
        wt.append(w)
    psi, wt = np.concatenate(psi), np.concatenate(wt)
    found_by = "classifier" if classifier is not None else "colour rule"
    if psi.size < MIN_EDGES:
        reason = f"too few shadow edges on the ground ({psi.size})"
        return Cue("cast_shadows", False, detail={"reason": reason, "edges": int(psi.size), "edges_by": found_by})
    s = np.sum(wt * np.exp(2j * psi))
    resultant = float(abs(s) / wt.sum())
    detail = {"edges": int(psi.size), "resultant": resultant, "axial": True, "edges_by": found_by}
    if resultant < MIN_RESULTANT:
        reason = f"the shadows on the ground point every way ({resultant:.2f})"
        return Cue("cast_shadows", False, detail={**detail, "reason": reason})
    axis = float(np.angle(s) / 2.0)
    sigma = min(WIDTH_AT_FULL_RESULTANT_DEG / resultant, MAX_WIDTH_DEG)
    detail.update(axis_world=[float(np.sin(axis)), float(np.cos(axis)), 0.0],
                  axis_azimuth_deg=float(np.degrees(axis) % 180.0))
    return Cue("cast_shadows", True, None, sigma, detail, axial_loglik(axis, sigma))
