"""The cast-shadows cue: the sun's azimuth, up to its opposite, read from the edges of the shadows on the
ground (after Lalonde, Efros and Narasimhan, "Estimating the natural illumination conditions from a single
outdoor image", IJCV 2012). The scene cue that carries the azimuth when neither the sun nor much sky is in
view.

The shadow that a vertical edge (a trunk, a pole, a person, a wall's corner) casts on level ground runs along
the sun's azimuth; under a sun that is not high, such long shadows dominate the shadow boundaries on the
ground. A shadow boundary is found where the log luminance changes strongly and the dark side is bluer (a
shadow is lit by the sky alone): the gradient of log luminance points against the gradient of log(blue / red).
Each such pixel below the horizon is projected with its edge's tangent (from the structure tensor) onto the
ground plane through the pose and the field of view, and the tangents' orientations on the ground, doubled (an
axis, not a direction), are averaged with the gradient magnitude as the weight. The mean resultant length says
how much one orientation dominates: under a high sun the shadows are short blobs, every orientation is seen,
and the cue does not fire.

Its likelihood is a von Mises distribution of twice the azimuth difference, looser for a higher sun (a density
of the azimuth given the elevation): it leaves the elevation, bar a slight lean toward lower suns, and which
of the two opposite azimuths, to the other cues. A static camera without poses is read as level
(:func:`estimator.core.fusion.cue_poses`); its pitch error turns the ground's orientations a little. Pure
numpy; the thresholds were chosen on the validation footage (docs/cues.md).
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


def shadow_edges(frame_u8: np.ndarray, hfov_deg: float, R_world_from_camera) -> tuple[np.ndarray, np.ndarray]:
    """(orientation on the ground in radians, clockwise from north, modulo pi; weight) of every shadow-edge
    pixel of one frame below the horizon."""
    lin = srgb_decode_u8(frame_u8[..., :3]) + 1e-4
    log_l = np.log(lin @ np.array([0.2126, 0.7152, 0.0722]))
    blue = np.log(lin[..., 2]) - np.log(lin[..., 0])
    gy, gx = np.gradient(log_l)
    by, bx = np.gradient(blue)
    g = np.hypot(gx, gy)
    bluer = -(gx * bx + gy * by) / (g * np.hypot(bx, by) + 1e-9)
    below = frame_directions(frame_u8.shape[:2], hfov_deg, R_world_from_camera)[..., 2] < -np.sin(
        np.radians(GROUND_BELOW_DEG))
    m = below & (g > EDGE_MIN_GRADIENT) & (bluer > EDGE_MIN_BLUE)
    vv, uu = np.nonzero(m)
    if vv.size == 0:
        return np.zeros(0), np.zeros(0)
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
    step = d1[ok] / -d1[ok, 2:3] - d0[ok] / -d0[ok, 2:3]  # on the ground plane one unit below the camera
    return np.arctan2(step[:, 0], step[:, 1]), g[m][ok]


def cast_shadow_cue(frames, poses, hfovs) -> Cue:
    """The cast-shadows cue of a footage in the frame of ``poses`` (see the module docstring)."""
    psi, wt = [], []
    for f, R, hf in zip(frames, poses, hfovs):
        p, w = shadow_edges(f, hf, R)
        psi.append(p)
        wt.append(w)
    psi, wt = np.concatenate(psi), np.concatenate(wt)
    if psi.size < MIN_EDGES:
        reason = f"too few shadow edges on the ground ({psi.size})"
        return Cue("cast_shadows", False, detail={"reason": reason, "edges": int(psi.size)})
    s = np.sum(wt * np.exp(2j * psi))
    resultant = float(abs(s) / wt.sum())
    detail = {"edges": int(psi.size), "resultant": resultant, "axial": True}
    if resultant < MIN_RESULTANT:
        reason = f"the shadows on the ground point every way ({resultant:.2f})"
        return Cue("cast_shadows", False, detail={**detail, "reason": reason})
    axis = float(np.angle(s) / 2.0)
    sigma = min(WIDTH_AT_FULL_RESULTANT_DEG / resultant, MAX_WIDTH_DEG)
    detail.update(axis_world=[float(np.sin(axis)), float(np.cos(axis)), 0.0],
                  axis_azimuth_deg=float(np.degrees(axis) % 180.0))
    return Cue("cast_shadows", True, None, sigma, detail, axial_loglik(axis, sigma))
