"""Physically grounded sun cues, beyond the reference (which has none): the visible sun, its glare and the sky
gradient (docs/cues.md).

All read the 8-bit frames that the estimators see, through the camera poses and fields of view, and work in
the world frame (+Z up, +Y north, +X east). Each returns a :class:`Cue`: what it said (a unit world sun
vector), whether it fired, its angular width and a log-likelihood over candidate sun directions that
:mod:`estimator.core.fusion` adds up.

**Visible sun** (:func:`visible_sun_cue`). In every frame, the fully clipped blobs (all three channels at
the top of the range) are labelled. A sun disc with its glare is *compact* (it fills most of its enclosing
circle), *a degree or a few across* (never a large part of the frame), *whole* (not cut by the frame's
edge), sits *in a bloom* (its surroundings stay bright and do not brighten outward) and lies *on or above
the horizon* when the pose says where that is. White walls are large or angular, specular glints are tiny
and below the horizon, an overcast sky is clipped over a large area. A clear sky around a high sun is no
brighter than mid-grey in 8 bits and a small disc is only a few pixels at the working width, so a blob that
holds nearly all of a frame's clipped pixels (*alone*) may be smaller and sit in a fainter bloom, provided it
is round by its second moments (a line or a streak is not), its surroundings still fall off outward and that
bloom is even all round (a clipped patch of hazy sky beside a tree is bright on one side only). The
blob centre through the intrinsics and the pose is a near-exact sun.

**Glare** (:func:`glare_cue`). The mean direction of the clipped sky pixels, in frames where the clipped sky
does not run from edge to edge: broad, but it reads low suns behind trees or cloud and glare too large for a
disc.

**Sky** (:func:`sky_cue`). Sky pixels follow a documented rule (:func:`sky_mask`): above the horizon, smooth
(small gradient of log luminance), not vegetation-green, not dark, and in a region that reaches the top of
the frame. Their luminance, linearised as sRGB, is fitted by Preetham's distribution (Appendix A, Eq. A.2) in
the log domain, ``log Y = a log F(theta, gamma; sun, T) + h b(theta) + c_frame``: one exposure offset per
frame, one shared slope ``a`` that absorbs the unknown tone curve's contrast, and a free horizon-brightening
term ``h b`` (real and physically based skies brighten toward the horizon more than Preetham's). For every
candidate sun and turbidity the nuisances have a closed form, so the whole sphere of candidates is scored at
once (a coarse grid, then a fine one around the best). Clipped pixels must be predicted at least as bright as
the clip level. The residual profile becomes the log-likelihood, counting one independent view per distinct
camera orientation (a static camera's frames repeat one view); a sky with too little dynamic range or too few
pixels (overcast, no sky in view) makes the cue not fire.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace

import numpy as np

from .crops import srgb_decode, srgb_decode_u8
from .defaults import CLIP_LEVEL, WORK_WIDTH  # noqa: F401  (CLIP_LEVEL: an 8-bit value at or above it is clipped)
from .geometry import camera_pose, pixel_direction_camera, rotation_angle_deg
from .morphology import box_mean3, connected_to_top, erode4, label4
from .sky import XYZ_TO_SRGB, ZENITH_x, ZENITH_y, luminance, perez_coefficients

SUN_MAX_RADIUS_DEG = 14.0  # a clipped sun blob (disc plus glare) is at most this big at ordinary exposures
SUN_MIN_COMPACTNESS = 0.6  # blob area / area of its enclosing circle
SUN_MIN_RADIUS_DEG = 0.75  # a sun's clipped core with its glare is never smaller at ordinary exposures
SUN_MIN_PIXELS = 4  # at the working width (WORK_WIDTH px): single clipped pixels are noise and JPEG ringing
SUN_SIGMA_DEG = 2.0  # angular uncertainty of a detected sun
SUN_MIN_ELEVATION_DEG = -3.0  # through a known pose: lower is a reflection, a lamp, a glint on the ground
SUN_MIN_RING = 0.72  # mean 8-bit level (0-1) of the ring just outside a sun blob: a disc sits in its bloom
# A blob alone in its frame (it holds SUN_ALONE_SHARE of the clipped pixels): the disc of a high sun in a clear
# sky, a few pixels across in a mid-grey bloom. Chosen on validation footage (98000+, spent as a test split on
# 2026-12-19) and 71000+, cut into pans, plates and random views. On 98000+, 22 pieces of 51 with the sun in
# view read within 5 deg against 12 by the rule above alone, with no more false detections (6 either way,
# before the sequence check); the evenness below then removed the one it added on 71000+.
SUN_ALONE_SHARE = 0.9
SUN_ALONE_MIN_PIXELS = 4  # the roundness below refuses every 2- and 3-pixel blob anyway
SUN_ALONE_MAX_RADIUS_DEG = 5.0
SUN_ALONE_MIN_ROUNDNESS = 0.6  # area / (2 pi trace of the pixel covariance): 0.8-0.95 for a disc, 0.3 for a streak
SUN_ALONE_MIN_RING = 0.5
SUN_ALONE_MIN_EVENNESS = 0.78  # darkest / brightest quarter of its bloom: a sun's fades alike all round (0.79-1
# on those pieces), a clipped patch of hazy sky beside a tree does not (0.59-0.74)
SKY_MIN_SIGMA_DEG = 3.0
GRID_N = 600  # candidate suns of the sky fit's coarse search and of the fusion (one grid: evaluated once)
GRID_MIN_ELEVATION_DEG = -5.0
GLARE_SIGMA_DEG = 15.0
HORIZON_SCALE_DEG = 12.0  # e-folding elevation of the free horizon-brightening term
CHROMA_WEIGHT = 1.0  # weight of the sky fit's chromaticity terms (0: luminance only); chosen on validation
SKY_TURBIDITIES = (2.0, 2.6, 3.4, 4.5, 6.5)
SKY_BLUISH = True  # keep only sky pixels at least SKY_BLUE_RATIO as blue as red (drops haze, warm walls)
SKY_BLUE_RATIO = 1.0  # chosen on validation footage
SCORE_THREADS = min(4, os.cpu_count() or 1)  # threads that score the sky fit's candidate suns at once
SCORE_BLOCK = 32  # candidate suns per block: 32 x 720 sky pixels is 184 kB an array, cache-sized
LOG_CLIP = float(np.log(luminance(srgb_decode(np.full(3, CLIP_LEVEL / 255.0)))))


@dataclass
class Cue:
    """One cue's vote. ``loglik(dirs (N, 3)) -> (N,)`` is relative (0 at its best); ``sigma_deg`` is the
    cue's own angular uncertainty (from the width of its likelihood)."""

    name: str
    fired: bool
    sun_world: np.ndarray | None = None
    sigma_deg: float = 180.0
    detail: dict = field(default_factory=dict)
    loglik: object = None  # callable or None
    weight: float = 0.0  # set by the fusion: this cue's share of the fused posterior's precision

    def tempered(self, temperature: float) -> "Cue":
        """This cue with its likelihood widened: the log-likelihood divided by ``temperature`` and the width
        times its square root (a sky's pixels are not independent; the fusion's calibration sets it)."""
        if temperature == 1.0 or self.loglik is None:
            return self
        base = self.loglik
        return replace(self, sigma_deg=self.sigma_deg * float(np.sqrt(temperature)),
                       loglik=lambda dirs: base(dirs) / temperature)

    def turned(self, R) -> "Cue":
        """This cue with its sun (and each clicked shadow's, for the shadow cue) in another frame:
        ``R @ v`` (``R`` = R_new_from_old)."""
        R = np.asarray(R, dtype=np.float64)
        if self.detail.get("axis_world") is not None:  # an axis of azimuths (the cast shadows), no sun
            # its azimuth stays the one read in the cues' frame (level where the camera was taken to be level)
            a = R @ np.asarray(self.detail["axis_world"], dtype=np.float64)
            return replace(self, detail={**self.detail, "axis_world": [float(x) for x in a]})
        if self.sun_world is None:
            return self
        detail = self.detail
        if detail.get("shadows"):
            detail = {**detail, "shadows": [{**s, "sun_world": [float(x) for x in R @ np.asarray(s["sun_world"])]}
                                            for s in detail["shadows"]]}
        return replace(self, sun_world=R @ np.asarray(self.sun_world), detail=detail)

    def as_json(self) -> dict:
        out = {
            "fired": bool(self.fired),
            "weight": float(self.weight),
            "sigma_deg": float(self.sigma_deg) if np.isfinite(self.sigma_deg) else None,
        }
        if self.sun_world is not None:
            out["sun_world"] = [float(x) for x in self.sun_world]
        out.update({k: v for k, v in self.detail.items() if isinstance(v, (int, float, str, bool, list))})
        return out


def vmf_loglik(mu: np.ndarray, sigma_deg: float):
    """Von Mises-Fisher log-likelihood around ``mu`` with angular standard deviation ``sigma_deg``."""
    kappa = 1.0 / np.radians(max(sigma_deg, 0.1)) ** 2
    mu = np.asarray(mu, dtype=np.float64)

    def f(dirs):
        return kappa * (np.asarray(dirs) @ mu - 1.0)

    return f


def level_pose() -> np.ndarray:
    """The pose assumed for a static camera without poses: level, world = that camera's frame turned so that
    its up (+Y camera) is world +Z. ``R_static_world_from_level_world`` is this matrix transposed."""
    return camera_pose(0.0, 0.0, 0.0)


def frame_directions(shape: tuple[int, int], hfov_deg: float, R_world_from_camera) -> np.ndarray:
    """World directions (H, W, 3) of every pixel centre of a frame."""
    h, w = shape
    vv, uu = np.mgrid[0:h, 0:w]
    d = pixel_direction_camera(uu + 0.5, vv + 0.5, w, h, hfov_deg)
    return d @ np.asarray(R_world_from_camera).T


def _linear_luminance(frame_u8: np.ndarray) -> np.ndarray:
    return luminance(srgb_decode_u8(frame_u8[..., :3]))


# ------------------------------------------------------------------------------------------- visible sun


def _annulus(shape, cy: float, cx: float, r0: float, r1: float):
    """(rows, columns, offsets dy, dx) of the pixels whose centres lie in the annulus r0 <= r < r1 about
    (cy, cx), inside a frame of ``shape``."""
    h, w = shape
    y0, y1 = int(max(0, np.floor(cy - r1))), int(min(h, np.ceil(cy + r1) + 1))
    x0, x1 = int(max(0, np.floor(cx - r1))), int(min(w, np.ceil(cx + r1) + 1))
    yy, xx = np.mgrid[y0:y1, x0:x1]
    dy, dx = yy + 0.5 - cy, xx + 0.5 - cx
    r = np.hypot(dy, dx)
    m = (r >= r0) & (r < r1)
    return yy[m], xx[m], dy[m], dx[m]


def _ring_mean(lum: np.ndarray, cy: float, cx: float, r0: float, r1: float) -> tuple[float, float]:
    """(mean, fraction of the ring inside the frame) of ``lum`` in the annulus r0 <= r < r1 about (cy, cx)."""
    yy, xx, _, _ = _annulus(lum.shape, cy, cx, r0, r1)
    if len(yy) == 0:
        return 0.0, 0.0
    return float(lum[yy, xx].mean()), float(len(yy) / max(np.pi * (r1**2 - r0**2), 1e-9))


def _ring_evenness(lum: np.ndarray, cy: float, cx: float, r0: float, r1: float) -> float:
    """The darkest quarter's mean over the brightest's in the annulus r0 <= r < r1 about (cy, cx) (quarters
    outside the frame left out): about 1 for a bloom that fades alike all round, low where one side is a
    tree, a roof or the ground."""
    yy, xx, dy, dx = _annulus(lum.shape, cy, cx, r0, r1)
    quarter = np.floor((np.arctan2(dy, dx) + np.pi) / (np.pi / 2)).astype(int) % 4
    means = [lum[yy[q], xx[q]].mean() for k in range(4) if (q := quarter == k).any()]
    return float(min(means) / max(max(means), 1e-9)) if means else 0.0


def _roundness(ys: np.ndarray, xs: np.ndarray) -> float:
    """How round a pixel blob (2 pixels or more) is by its second moments: area / (2 pi trace of its sample
    covariance, each pixel a unit square): 0.8-0.95 for a disc or a square of 5 pixels and more, 0.3 for a
    5-pixel line."""
    var = float(np.var(ys, ddof=1) + np.var(xs, ddof=1)) + 1.0 / 6.0
    return float(min(1.0, len(ys) / (2 * np.pi * var)))


def detect_sun_blob(frame_u8: np.ndarray, hfov_deg: float, R_world_from_camera=None,
                    min_elevation_deg: float = SUN_MIN_ELEVATION_DEG) -> dict | None:
    """The best sun-disc candidate of one frame, or None: ``{"u", "v" (pixel centre), "radius_deg",
    "compactness", "bloom", "score", "alone", "sun_camera"}``. See the module docstring for the rule; a blob
    lower than ``min_elevation_deg`` through the pose is a reflection or a glint (without a pose the horizon is
    not checked)."""
    img = np.asarray(frame_u8)
    h, w = img.shape[:2]
    clipped = np.all(img[..., :3] >= CLIP_LEVEL, axis=-1)
    n_clip = int(clipped.sum())
    if n_clip == 0 or n_clip > 0.25 * h * w:  # nothing clipped, or a blown-out frame (overcast, white sky)
        return None
    deg_per_px = hfov_deg / w
    lum = img[..., :3].astype(np.float64).mean(axis=-1) / 255.0
    labels, n = label4(clipped)
    if n == 0:
        return None
    idx = np.arange(1, n + 1)
    areas = np.bincount(labels.ravel(), minlength=n + 1)[1:].astype(np.float64)
    best = None
    for k in idx[np.argsort(-areas)][:8]:
        ys, xs = np.nonzero(labels == k)
        area = len(ys)
        if ys.min() == 0 or xs.min() == 0 or ys.max() == h - 1 or xs.max() == w - 1:
            continue  # cut by the frame: part of something bigger outside it (the glare cue reads those)
        cy, cx = ys.mean() + 0.5, xs.mean() + 0.5
        r_max = float(np.sqrt(np.max((ys + 0.5 - cy) ** 2 + (xs + 0.5 - cx) ** 2))) + 0.5
        radius_deg = r_max * deg_per_px
        compact = min(1.0, area / (np.pi * r_max**2))
        rb = max(r_max, 1.5)
        m2, cov2 = _ring_mean(lum, cy, cx, rb, 2 * rb + 1)
        m4, _ = _ring_mean(lum, cy, cx, 3 * rb + 1, 5 * rb + 2)
        if cov2 < 0.6:  # mostly outside the frame: the blob sits on the border, its bloom cannot be read
            continue
        bloom = m2 - 0.5 * m4  # bright close by, falling off outward
        disc = (SUN_MIN_RADIUS_DEG <= radius_deg <= SUN_MAX_RADIUS_DEG and area >= SUN_MIN_PIXELS
                and compact >= SUN_MIN_COMPACTNESS and m2 >= SUN_MIN_RING and m4 <= m2)
        alone = not disc and (
            area >= SUN_ALONE_SHARE * n_clip and area >= SUN_ALONE_MIN_PIXELS
            and radius_deg <= SUN_ALONE_MAX_RADIUS_DEG and m2 >= SUN_ALONE_MIN_RING and m4 < m2
            and (roundness := _roundness(ys, xs)) >= SUN_ALONE_MIN_ROUNDNESS
            and _ring_evenness(lum, cy, cx, rb, 2 * rb + 1) >= SUN_ALONE_MIN_EVENNESS
        )
        if not (disc or alone):
            continue
        sun_camera = pixel_direction_camera(cx, cy, w, h, hfov_deg)
        if R_world_from_camera is not None:
            el = float(
                np.degrees(np.arcsin(np.clip((np.asarray(R_world_from_camera) @ sun_camera)[2], -1, 1)))
            )
            if el < min_elevation_deg:  # below the horizon: a reflection, a lamp, a glint on the ground
                continue
        score = float((roundness if alone else compact) * min(1.0, bloom / 0.5))
        if best is None or score > best["score"]:
            best = {
                "u": float(cx),
                "v": float(cy),
                "radius_deg": radius_deg,
                "compactness": float(compact),
                "bloom": float(bloom),
                "score": score,
                "alone": bool(alone),
                "sun_camera": sun_camera,
            }
    return best


# Through a guessed pose a disc may lie this far below its horizon (the true discs of the validation plates:
# down to -6.3 deg); a glint on the ground of a level plate lies lower.
SUN_ASSUMED_MIN_ELEVATION_DEG = -15.0
SUN_AGREE_DEG = 4.0  # detections of one sun in several frames of a posed sequence agree within this
SUN_MIN_SUPPORT = 0.5  # share of the frames that see a detection's direction and detect it there too


def _frame_sees(R, d_world, hfov_deg: float, shape, margin: float = 0.8) -> bool:
    """Whether world direction ``d_world`` falls well inside a frame (within ``margin`` of its half-widths)."""
    v = np.asarray(R).T @ d_world
    if v[2] >= -1e-6:
        return False
    h, w = shape[:2]
    t = np.tan(np.radians(hfov_deg) / 2)
    return abs(v[0] / -v[2]) <= margin * t and abs(v[1] / -v[2]) <= margin * t * h / w


def consistent_hits(hits, poses, hfovs, shapes, one_view: bool | None = None) -> tuple[list, int]:
    """The detections that a posed sequence confirms: the sun stays put in the world, so the other frames
    whose view holds a detection's direction must detect it there too (within :data:`SUN_AGREE_DEG`), at least
    :data:`SUN_MIN_SUPPORT` of them. A sky gap among leaves is seen from one place only and shifts, flickers
    or closes as the camera moves; a real disc does not. ``one_view``: the frames are one view and confirm
    nothing (a locked-off camera); by default, where the poses hold fewer than two distinct views. A camera
    that walks down a lane looking one way has one such view but moves, and its frames do confirm. Returns
    (kept hits, how many were dropped)."""
    if distinct_views(poses) < 2 if one_view is None else one_view:
        return hits, 0
    kept = []
    for hit in hits:
        d = hit[1]
        others = [i for i, (R, hf, sh) in enumerate(zip(poses, hfovs, shapes))
                  if i != hit[3] and _frame_sees(R, d, hf, sh)]
        if not others:
            kept.append(hit)  # nothing else to confirm it with
            continue
        found = sum(any(h[3] == i and np.degrees(np.arccos(np.clip(h[1] @ d, -1, 1))) <= SUN_AGREE_DEG
                        for h in hits) for i in others)
        if found / len(others) >= SUN_MIN_SUPPORT:
            kept.append(hit)
    return kept, len(hits) - len(kept)


def visible_sun_cue(frames, poses, hfovs, min_score: float = 0.35, poses_assumed: bool = False,
                    one_view: bool | None = None) -> Cue:
    """The visible-sun cue over a sequence: every frame's blob (if any) through its pose, kept where the other
    frames confirm it (:func:`consistent_hits`), combined as the mean of the detections; fires when at least
    one frame detects a sun with a score of ``min_score``. ``poses_assumed``: the poses are a guess (a static
    plate taken to be level, :func:`estimator.core.fusion.cue_poses`), so a disc down to
    :data:`SUN_ASSUMED_MIN_ELEVATION_DEG` below their horizon is kept: a plate pitched up at a low sun shows it
    there when too little of its sky falls below that horizon to tilt it."""
    hits = []
    for i, (img, R, hf) in enumerate(zip(frames, poses, hfovs)):
        b = detect_sun_blob(img, hf, R, SUN_ASSUMED_MIN_ELEVATION_DEG if poses_assumed else SUN_MIN_ELEVATION_DEG)
        if b is not None and b["score"] >= min_score:
            hits.append((b["score"], np.asarray(R) @ b["sun_camera"], R, i))
    hits, dropped = consistent_hits(hits, poses, hfovs, [np.shape(f) for f in frames], one_view=one_view)
    detail = {"frames_detected": int(len(hits)), "frames": len(frames)}
    if dropped:
        detail["unconfirmed"] = int(dropped)
    if not hits:
        if dropped:
            detail["reason"] = "the bright spots are not where the other frames see them (gaps among leaves?)"
        return Cue("visible_sun", False, None, 180.0, detail)
    wts = np.array([h[0] for h in hits])
    v = (wts[:, None] * np.stack([h[1] for h in hits])).sum(axis=0)
    v /= np.linalg.norm(v)
    # distinct views that agree make it surer (a static camera's frames are one view); disagreement widens it
    scatter = float(np.degrees(np.sqrt(np.mean([np.arccos(np.clip(h[1] @ v, -1, 1)) ** 2 for h in hits]))))
    sigma = float(np.hypot(SUN_SIGMA_DEG / np.sqrt(distinct_views([h[2] for h in hits])), scatter))
    detail["score"] = float(wts.max())
    return Cue("visible_sun", True, v, sigma, detail, vmf_loglik(v, sigma))


# ------------------------------------------------------------------------------------------------- sky


def sky_mask(frame_u8: np.ndarray, dirs_world: np.ndarray | None = None) -> np.ndarray:
    """Boolean sky mask of one frame by rule (module docstring): above the horizon (where the pose says),
    smooth, not green, not dark, connected to the top rows of the frame."""
    img = np.asarray(frame_u8)[..., :3].astype(np.float64) / 255.0
    h, w = img.shape[:2]
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    v = img.max(axis=-1)
    lum = np.log(np.maximum(_linear_luminance(frame_u8), 1e-4))
    sm = box_mean3(lum)
    gy, gx = np.gradient(sm)
    grad = np.hypot(gx, gy) * (w / WORK_WIDTH)  # per pixel at the estimators' working width
    clipped = np.all(img >= CLIP_LEVEL / 255.0, axis=-1)
    ok = (grad < 0.12) | clipped
    ok &= v > 0.3
    ok &= ~((g > b * 1.08) & (g > r * 1.02))  # foliage, lawn
    ok &= ~((r > b * 1.5) & (v < 0.6))  # brown, brick, dark warm surfaces
    if SKY_BLUISH:
        ok &= (b >= SKY_BLUE_RATIO * r) | clipped
    if dirs_world is not None:
        ok &= dirs_world[..., 2] > np.sin(np.radians(0.5))
    ok = erode4(ok)
    if not ok.any():
        return ok
    return connected_to_top(ok, max(2, h // 10))


@dataclass
class SkySamples:
    dirs: np.ndarray  # (N, 3) world directions of unclipped sky pixels
    log_y: np.ndarray  # (N,) log linear luminance
    frame: np.ndarray  # (N,) frame index
    clipped_dirs: np.ndarray  # (M, 3) world directions of clipped sky pixels
    clipped_frame: np.ndarray  # (M,) their frame index
    fraction: float  # mean sky fraction of the frames
    glare: list  # per frame: (clipped sky pixels, mean direction or None, sky pixels, RMS radius deg, span)
    log_chroma: np.ndarray | None = None  # (N, 2) log(B / G), log(R / G) of the unclipped sky pixels, linear


def gather_sky(frames, poses, hfovs, per_frame: int = 90, seed: int = 0) -> SkySamples:
    rng = np.random.default_rng(seed)
    dirs, ly, fi, cdirs, cfi, fr, glare, lc = [], [], [], [], [], [], [], []
    for i, (img, R, hf) in enumerate(zip(frames, poses, hfovs)):
        img = np.asarray(img)
        d = frame_directions(img.shape[:2], hf, R)
        m = sky_mask(img, d)
        fr.append(float(m.mean()))
        clipped = np.all(img[..., :3] >= CLIP_LEVEL, axis=-1)
        sel = np.flatnonzero(m & ~clipped)
        if len(sel) > per_frame:
            sel = rng.choice(sel, per_frame, replace=False)
        lin = srgb_decode_u8(img[..., :3].reshape(-1, 3)[sel])
        y = luminance(lin)
        dirs.append(d.reshape(-1, 3)[sel])
        ly.append(np.log(np.maximum(y, 1e-4)))
        lg = np.log(np.maximum(lin, 1e-4))
        lc.append(np.stack([lg[:, 2] - lg[:, 1], lg[:, 0] - lg[:, 1]], axis=-1))
        fi.append(np.full(len(sel), i))
        csel = np.flatnonzero(m & clipped)
        if len(csel):
            cd = d.reshape(-1, 3)[csel]
            gl = cd.sum(axis=0)
            gl /= max(np.linalg.norm(gl), 1e-12)
            size = float(np.degrees(np.sqrt(np.mean(np.arccos(np.clip(cd @ gl, -1, 1)) ** 2))))
            span = float((m & clipped).any(axis=0).mean())  # share of the frame's width it covers
            glare.append((int(len(csel)), gl, int(m.sum()), size, span))
        else:
            glare.append((0, None, int(m.sum()), 0.0, 0.0))
        if len(csel) > 20:
            csel = rng.choice(csel, 20, replace=False)
        cdirs.append(d.reshape(-1, 3)[csel])
        cfi.append(np.full(len(csel), i))
    return SkySamples(
        np.concatenate(dirs),
        np.concatenate(ly),
        np.concatenate(fi),
        np.concatenate(cdirs),
        np.concatenate(cfi),
        float(np.mean(fr)) if fr else 0.0,
        glare,
        np.concatenate(lc) if lc else np.zeros((0, 2)),
    )


def candidate_directions(n: int, min_elevation_deg: float = -2.0) -> np.ndarray:
    """About ``n`` near-uniform directions (Fibonacci sphere) with elevation above ``min_elevation_deg``."""
    lo = np.sin(np.radians(min_elevation_deg))
    m = int(np.ceil(n * 2 / (1 - lo)))
    k = np.arange(m) + 0.5
    z = 1 - 2 * k / m
    phi = np.pi * (1 + 5**0.5) * k
    rxy = np.sqrt(1 - z**2)
    d = np.stack([rxy * np.cos(phi), rxy * np.sin(phi), z], axis=-1)
    return d[z >= lo]


class SkyFit:
    """Closed-form nuisance fit of ``log Y = a x + c_f`` for candidate suns; see the module docstring.

    The Perez terms that depend only on a pixel (its zenith angle) are computed once per turbidity, and the
    angles to the candidate suns once per candidate set, so scoring a candidate costs a few multiply-adds
    per pixel."""

    A_RANGE = (0.35, 2.5)  # slope bounds: the tone curve's contrast in the log domain
    C_RANGE = (0.3, 3.0)  # slope bounds of the chromaticity terms (tone curves change saturation)
    chroma_weight = CHROMA_WEIGHT
    H_RANGE = (-1.0, 3.0)  # bounds of the extra horizon brightening (log units at the horizon)
    horizon = True

    def __init__(self, s: SkySamples, turbidities=SKY_TURBIDITIES):
        self.s = s
        self.turbidities = tuple(turbidities)
        self.n_frames = (
            int(
                max(
                    s.frame.max() if len(s.frame) else -1,
                    s.clipped_frame.max() if len(s.clipped_frame) else -1,
                )
            )
            + 1
        )
        nf = max(self.n_frames, 1)
        self._onehot = np.eye(nf)[s.frame]
        self._counts = np.maximum(self._onehot.sum(axis=0), 1)
        self._frame_mean_y = (self._onehot.T @ s.log_y) / self._counts
        self.y_c = s.log_y - self._frame_mean_y[s.frame]
        self.var_y = float(np.mean(self.y_c**2)) if len(s.log_y) else 0.0
        self._yy = float(self.y_c @ self.y_c)
        self._dirs_all = np.concatenate([s.dirs, s.clipped_dirs])
        theta = np.minimum(np.arccos(np.clip(self._dirs_all[:, 2], -1, 1)), np.pi / 2 - 1e-3)
        self._coef = {t: perez_coefficients(t)[0] for t in self.turbidities}
        self._theta_term = {t: np.log(1 + c[0] * np.exp(c[1] / np.cos(theta))) for t, c in self._coef.items()}
        self._n = len(s.log_y)
        # the free horizon-brightening regressor (depends on the pixel only), frame-demeaned
        el = np.pi / 2 - theta
        self._b_all = np.exp(-el / np.radians(HORIZON_SCALE_DEG))
        b = self._b_all[: self._n]
        self._bm = (b @ self._onehot) / self._counts
        self._bc = b - self._bm[s.frame]
        self._bb = float(self._bc @ self._bc)
        self._by = float(self._bc @ self.y_c)
        # chromaticity: observed log(B/G), log(R/G), demeaned per frame (a white balance per frame)
        self._chroma = self.chroma_weight > 0 and s.log_chroma is not None and len(s.log_chroma) == self._n
        if self._chroma:
            cm = (self._onehot.T @ s.log_chroma) / self._counts[:, None]
            self._oc = s.log_chroma - cm[s.frame]
            self._var_c = np.maximum(np.mean(self._oc**2, axis=0), 1e-6)
            th = theta[: self._n]
            self._cxy = {t: perez_coefficients(t)[1:] for t in self.turbidities}
            # Perez's pixel term 1 + A exp(B / cos theta) of x and y, linear (the chromaticity is a product)
            self._theta_xy = {
                t: tuple(1 + c[0] * np.exp(c[1] / np.cos(th)) for c in cc)
                for t, cc in self._cxy.items()
            }
            self._oc_sq = np.sum(self._oc**2, axis=0)  # per channel, over the pixels

    def scores(self, suns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(min over the turbidities of the mean squared residual (S,), the turbidity reaching it (S,)) for
        candidate suns (S, 3). Candidates are scored in blocks of ``SCORE_BLOCK``, small enough that a
        block's candidates x pixels arrays stay in the CPU's cache, and the blocks in parallel threads where
        there are cores (numpy releases the GIL). Every candidate's score is computed alone, whatever the
        blocks."""
        suns = np.asarray(suns, dtype=np.float64)
        blocks = [suns[i:i + SCORE_BLOCK] for i in range(0, len(suns), SCORE_BLOCK)]
        threads = min(len(blocks), SCORE_THREADS)
        if threads > 1:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(threads) as pool:
                parts = list(pool.map(self._score_block, blocks))
        else:
            parts = [self._score_block(b) for b in blocks]
        r = np.concatenate(parts, axis=1) if parts else np.zeros((len(self.turbidities), 0))
        k = np.argmin(r, axis=0)
        return r[k, np.arange(len(suns))], np.asarray(self.turbidities)[k]

    def _score_block(self, suns: np.ndarray) -> np.ndarray:
        """The residual of every turbidity (T, S) for candidate suns (S, 3)."""
        cosg = np.clip(suns @ self._dirs_all.T, -1, 1)
        gamma = np.arccos(cosg)
        theta_sun = np.minimum(np.arccos(np.clip(suns[:, 2], -1, 1)), np.pi / 2 - 1e-3)
        cosg2 = cosg**2
        out = []
        for t in self.turbidities:
            A, B, C, D, E = self._coef[t]
            x_all = np.multiply(gamma, D)
            np.exp(x_all, out=x_all)
            x_all *= C
            x_all += 1
            x_all += E * cosg2
            np.maximum(x_all, 1e-6, out=x_all)
            np.log(x_all, out=x_all)
            x_all += self._theta_term[t][None]
            x_all -= np.log(
                (1 + A * np.exp(B))
                * np.maximum(1 + C * np.exp(D * theta_sun) + E * np.cos(theta_sun) ** 2, 1e-6)
            )[:, None]
            r_t = self._residual(x_all)
            if self._chroma:
                r_t = r_t + self.chroma_weight * self.var_y * self._chroma_residual(t, gamma, cosg, theta_sun)
            out.append(r_t)
        return np.stack(out)

    def _chroma_residual(self, t: float, gamma, cosg, theta_sun) -> np.ndarray:
        """Mean over log(B/G) and log(R/G) of the fraction of their (per-frame demeaned) variance that
        Preetham's chromaticity (Eq. A.2, A.4) leaves unexplained, with a bounded slope each.

        Per candidate and pixel, x = x_zenith(sun) F(theta, gamma) / F(0, theta_sun) with Perez's F, a product
        of a pixel term (computed once), a candidate term and 1 + C exp(D gamma) + E cos^2 gamma: two
        exponentials and two logarithms per pixel and candidate. The fit's sums come from m @ observed and
        m^2 (the observations are frame-demeaned), so no demeaned copy of m is made."""
        n = self._n
        g, cg = gamma[:, :n], cosg[:, :n]
        cg2 = cg * cg
        ts = np.stack([theta_sun**3, theta_sun**2, theta_sun, np.ones_like(theta_sun)])
        tv = np.array([t * t, t, 1.0])
        xy = []
        for (A, B, C, D, E), pixel, zen in zip(self._cxy[t], self._theta_xy[t], (ZENITH_x, ZENITH_y)):
            f0 = (1 + A * np.exp(B)) * np.maximum(1 + C * np.exp(D * theta_sun) + E * np.cos(theta_sun) ** 2, 1e-6)
            z = (tv @ zen) @ ts
            q = np.multiply(g, D)  # in place from here: these arrays are candidates x pixels
            np.exp(q, out=q)
            q *= C
            q += 1
            q += E * cg2
            np.maximum(q, 1e-6, out=q)
            q *= np.multiply.outer(z / f0, pixel)
            xy.append(q)
        x, y = xy
        np.maximum(y, 1e-6, out=y)
        X = x / y
        Z = np.subtract(1, x, out=x)  # x is not needed again
        Z -= y
        Z /= y
        M = XYZ_TO_SRGB

        def channel(i):
            c = M[i, 0] * X
            c += M[i, 2] * Z
            c += M[i, 1]
            return np.maximum(c, 1e-6, out=c)

        gr = channel(1)
        res = 0.0
        for k, i in enumerate((2, 0)):  # log(B/G), log(R/G)
            m = channel(i)
            m /= gr
            np.log(m, out=m)
            mm = (m @ self._onehot) / self._counts  # per candidate and frame
            smm = np.einsum("sn,sn->s", m, m) - (mm * mm) @ self._counts  # sum of (m - frame mean)^2
            smo = m @ self._oc[:, k]  # = sum of (m - frame mean) * observed: the observed are demeaned
            b = np.clip(smo / np.maximum(smm, 1e-12), *self.C_RANGE)
            res = res + (self._oc_sq[k] - 2 * b * smo + b * b * smm) / n / self._var_c[k]
        return 0.5 * res

    def _residual(self, x_all: np.ndarray) -> np.ndarray:
        """``log Y = a x + h b + c_f``: slope ``a`` (bounded), horizon term ``h`` (bounded), offsets ``c_f``,
        least squares in closed form for every candidate at once, from sums over the pixels (``y_c`` and ``b``
        are frame-demeaned, so ``x`` needs no demeaned copy)."""
        x, xcl = x_all[:, : self._n], x_all[:, self._n :]
        xm = (x @ self._onehot) / self._counts
        sxx = np.einsum("sn,sn->s", x, x) - (xm * xm) @ self._counts  # sum of (x - frame mean)^2
        sxy = x @ self.y_c
        if self.horizon:
            sxb = x @ self._bc
            det = np.maximum(sxx * self._bb - sxb**2, 1e-12)
            a = (sxy * self._bb - sxb * self._by) / det
            a = np.clip(a, *self.A_RANGE)
            h = np.clip((self._by - a * sxb) / max(self._bb, 1e-12), *self.H_RANGE)
        else:
            a = np.clip(sxy / np.maximum(sxx, 1e-12), *self.A_RANGE)
            h, sxb = np.zeros_like(a), 0.0
        # the mean of (y_c - a x_c - h b_c)^2, expanded
        res = (self._yy - 2 * a * sxy - 2 * h * self._by + a * a * sxx + 2 * a * h * sxb
               + h * h * self._bb) / max(self._n, 1)
        if xcl.shape[1]:  # a clipped sky pixel must be predicted at least as bright as the clip level
            c = self._frame_mean_y[None] - a[:, None] * xm - h[:, None] * self._bm[None]  # exposure offsets
            pred = a[:, None] * xcl + h[:, None] * self._b_all[None, self._n :] + c[:, self.s.clipped_frame]
            res = res + np.mean(np.maximum(LOG_CLIP - pred, 0) ** 2, axis=1) * (xcl.shape[1] / x_all.shape[1])
        return res


def cap_directions(centre: np.ndarray, radius_deg: float, n: int) -> np.ndarray:
    """``n`` directions in a cap of ``radius_deg`` about ``centre`` (a spiral, centre included)."""
    c = np.asarray(centre, dtype=np.float64)
    a = np.array([1.0, 0, 0]) if abs(c[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(c, a)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(c, e1)
    k = np.arange(n)
    r = np.radians(radius_deg) * np.sqrt(k / max(n - 1, 1))
    phi = k * np.pi * (3 - 5**0.5)
    d = np.cos(r)[:, None] * c + np.sin(r)[:, None] * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def glare_cue(s: SkySamples, min_pixels: int = 3, max_span: float = 0.9) -> Cue:
    """The brightest sky lies around the sun: the mean direction of the clipped sky pixels, in the frames
    where the clipped sky does not run from edge to edge (an overcast sky blown out across the frame says
    nothing of the sun). Broad, and broader the larger the clipped region, but it fires on low suns behind
    trees or clouds and on glare too large for a disc, where neither the disc nor a clean gradient can be
    read."""
    hits = [
        (n, d, size)
        for n, d, sky, size, span in s.glare
        if d is not None and n >= min_pixels and span <= max_span
    ]
    detail = {"frames_with_glare": len(hits)}
    if not hits:
        return Cue("glare", False, None, 180.0, detail)
    v = np.sum([np.sqrt(n) * d for n, d, _ in hits], axis=0)
    v /= np.linalg.norm(v)
    scatter = float(np.degrees(np.sqrt(np.mean([np.arccos(np.clip(d @ v, -1, 1)) ** 2 for _, d, _ in hits]))))
    size = float(np.median([z for _, _, z in hits]))
    sigma = float(np.sqrt(GLARE_SIGMA_DEG**2 + scatter**2 + (0.5 * size) ** 2))
    detail["size_deg"] = round(size, 2)
    return Cue("glare", True, v, sigma, detail, vmf_loglik(v, sigma))


def distinct_views(poses, min_angle_deg: float = 3.0) -> int:
    """How many of the camera orientations differ from every earlier one by at least ``min_angle_deg``: a
    static camera's eight frames are one view of the sky, a pan's eight are eight."""
    kept: list[np.ndarray] = []
    for R in poses:
        R = np.asarray(R)
        if all(rotation_angle_deg(K.T @ R) >= min_angle_deg for K in kept):
            kept.append(R)
    return max(len(kept), 1)


def sky_cue(
    frames,
    poses,
    hfovs,
    seed: int = 0,
    n_coarse: int = None,
    min_pixels: int = 60,
    min_log_std: float = 0.05,
    samples: SkySamples | None = None,
) -> Cue:
    """The sky cue over a sequence (module docstring); the fusion widens it with :meth:`Cue.tempered`."""
    s = samples if samples is not None else gather_sky(frames, poses, hfovs, seed=seed)
    detail = {"pixels": int(len(s.log_y)), "sky_fraction": round(s.fraction, 4)}
    if len(s.log_y) < min_pixels:
        detail["reason"] = "too little sky in view"
        return Cue("sky", False, None, 180.0, detail)
    fit = SkyFit(s)
    detail["log_std"] = round(float(np.sqrt(fit.var_y)), 4)
    if np.sqrt(fit.var_y) < min_log_std:
        detail["reason"] = "the sky is too uniform (overcast or blown out)"
        return Cue("sky", False, None, 180.0, detail)
    n_coarse = n_coarse or GRID_N
    coarse = candidate_directions(n_coarse, GRID_MIN_ELEVATION_DEG)  # the fusion's grid too (memoised below)
    memo: dict = {}
    r, _ = fit.scores(coarse)
    order = np.argsort(r)
    fine = np.concatenate([cap_directions(coarse[i], 9.0, 40) for i in order[:3]])
    rf, tf = fit.scores(fine)
    k = int(np.argmin(rf))
    best, r_best, t_best = fine[k], float(rf[k]), float(tf[k])
    r2 = 1.0 - r_best / max(fit.var_y * (1 + (fit.chroma_weight if fit._chroma else 0.0)), 1e-12)
    # residual -> log-likelihood: Gaussian noise at the best fit's level over an effective number of pixels
    n_eff = min(len(s.log_y), 40 * distinct_views(poses))  # a repeated view adds no information
    sigma2 = max(r_best, 1e-4)

    memo[(coarse.shape, coarse[:1].tobytes(), coarse[-1:].tobytes())] = -0.5 * n_eff * (r - r_best) / sigma2
    memo[(fine.shape, fine[:1].tobytes(), fine[-1:].tobytes())] = -0.5 * n_eff * (rf - r_best) / sigma2

    def loglik(dirs, _fit=fit, _r=r_best, _s2=sigma2, _n=n_eff):
        dirs = np.asarray(dirs)
        key = (dirs.shape, dirs[:1].tobytes(), dirs[-1:].tobytes())
        if key not in memo:  # the fusion asks for the same grid again when it is re-weighted
            memo[key] = -0.5 * _n * (_fit.scores(dirs)[0] - _r) / _s2
        return memo[key]

    support = np.concatenate([coarse, fine])
    ll = np.concatenate([loglik(coarse), loglik(fine)])
    p = np.exp(ll - ll.max()) * np.concatenate(
        [
            np.full(len(coarse), 4 * np.pi / n_coarse / 2),
            np.full(len(fine), 2 * np.pi * (1 - np.cos(np.radians(9.0))) / 40),
        ]
    )
    p /= p.sum()
    spread = float(np.degrees(np.sqrt(np.sum(p * np.arccos(np.clip(support @ best, -1, 1)) ** 2))))
    detail.update({"r2": round(float(r2), 4), "turbidity": t_best, "fit_spread_deg": round(spread, 2)})
    fired = r2 > 0.2
    if not fired:
        detail["reason"] = "Preetham's gradient does not explain the sky"
        return Cue("sky", False, best, 180.0, detail)
    # the real sky is not Preetham's: never sharper than SKY_MIN_SIGMA_DEG
    sigma = max(spread, SKY_MIN_SIGMA_DEG)
    soften = min(1.0, (spread / sigma) ** 2) if spread > 0 else 1.0

    def loglik_soft(dirs, _f=loglik, _k=soften):
        return _k * _f(dirs)

    return Cue("sky", True, best, sigma, detail, loglik_soft)
