"""The sun from a cast shadow: three clicks on a plate (beyond the reference, which reads no shadows).

A vertical thing (a pole, a person, a door edge) stands on flat ground. Its foot (``base``), its top
(``top``) and the tip of its shadow (``tip``) are three image points. With the camera's pose and field of
view, the base and the tip are rays that meet the ground plane; the top is the point of the vertical through
the base that its ray passes closest to. The sun lies along the line from the shadow's tip through the top:

    sun_world ∝ (B - T) + H * z_up

where ``B`` and ``T`` are the base and the tip on the ground and ``H`` the object's height. The camera's
height above the ground scales ``B``, ``T`` and ``H`` together, so it cancels: only the pose and the field of
view are needed. The azimuth comes from the base and the tip, the elevation from the top and the tip.

Pixel coordinates are those of the frame as given: origin at the top-left corner of the image, x to the
right, y down, in pixels of the full-size frame (the centre of the top-left pixel is (0.5, 0.5)).

The uncertainty is propagated from the click precision (``click_px``, one standard deviation per
coordinate) through the numerical Jacobian of the construction, plus a floor for what clicks cannot see
(ground not quite flat, the object not quite vertical). Geometry that cannot be right is refused with
:class:`~estimator.core.errors.InputError`: a base or tip on or above the horizon, a base and a tip at the
same point, a top below the base.

Several shadows combine as a product of von Mises-Fisher likelihoods (:func:`combine_shadows`), which is
the ``shadow`` cue of the fusion (:func:`shadow_cue`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .defaults import DEFAULT_CLICK_PX, MAX_CLICK_PX
from .errors import InputError
from .geometry import check_rotation, elevation_azimuth, pixel_direction_camera
MODEL_FLOOR_DEG = 1.0  # what the clicks cannot see: uneven ground, a leaning object
MIN_BELOW_HORIZON = 1e-3  # a ground point's ray must point at least this far down (sine of its depression)
MIN_SHADOW_PX = 2.0  # base and tip closer than this (in the image) are the same point
DISAGREE_SIGMAS = 3.0
TOP_MISS_PX = 6.0  # a top clicked further than this from the vertical through its base is named


@dataclass(frozen=True)
class ShadowClicks:
    """One shadow's clicks on one frame: (x, y) pixels, origin top-left, y down, in a frame of
    ``image_size`` = (width, height) pixels seen with a horizontal field of view ``hfov_deg``."""

    base: tuple[float, float]
    top: tuple[float, float]
    tip: tuple[float, float]
    image_size: tuple[int, int]
    hfov_deg: float
    frame: str = ""


@dataclass(frozen=True)
class ShadowSun:
    """The sun that one shadow (or several) says: a world unit vector, its angular standard deviation and
    the elevation and azimuth (degrees) with their own standard deviations."""

    sun_world: np.ndarray
    sigma_deg: float
    elevation_deg: float
    azimuth_deg: float
    elevation_sigma_deg: float
    azimuth_sigma_deg: float
    height_ratio: float  # the object's height over the camera's height above the ground
    shadow_ratio: float  # the shadow's length over the object's height (1 / tan(elevation))
    frame: str = ""
    clicks_sigma_deg: float = 0.0  # the part of sigma_deg that the click precision gives (without the floor)
    floor_deg: float = MODEL_FLOOR_DEG  # the part that clicks cannot see, shared by every shadow of one scene
    top_miss_px: float = 0.0  # how far the top click lies from the vertical through the base, in pixels

    def as_json(self) -> dict:
        return {"frame": self.frame, "sun_world": [float(x) for x in self.sun_world],
                "sigma_deg": float(self.sigma_deg), "elevation_deg": float(self.elevation_deg),
                "azimuth_deg": float(self.azimuth_deg), "elevation_sigma_deg": float(self.elevation_sigma_deg),
                "azimuth_sigma_deg": float(self.azimuth_sigma_deg), "height_ratio": float(self.height_ratio),
                "shadow_ratio": float(self.shadow_ratio), "top_miss_px": float(self.top_miss_px)}


def _point(p, name: str, size: tuple[int, int]) -> np.ndarray:
    try:
        q = np.asarray(p, dtype=np.float64).reshape(2)
    except (TypeError, ValueError) as exc:
        raise InputError(f"shadow {name}: expected two pixel coordinates (x, y), got {p!r}") from exc
    if not np.all(np.isfinite(q)):
        raise InputError(f"shadow {name}: coordinates must be finite numbers, got {p!r}")
    w, h = size
    if not (0 <= q[0] <= w and 0 <= q[1] <= h):
        raise InputError(f"shadow {name}: ({q[0]:g}, {q[1]:g}) lies outside the {w}x{h} frame (origin top-left, "
                         f"y down)")
    return q


def _ground(d: np.ndarray, name: str) -> np.ndarray:
    """Where a world ray from the camera meets the ground plane one unit below it."""
    if d[2] > -MIN_BELOW_HORIZON:
        raise InputError(f"shadow {name}: the point lies on or above the horizon for this camera pose, so it cannot "
                         f"be on the ground; check the pose (or, without poses, that the camera is level)")
    return d / -d[2]


def _construct(R: np.ndarray, pts: np.ndarray, size: tuple[int, int], hfov_deg: float, check: bool):
    """(unnormalised sun vector, H, |B - T|) from the three points (3, 2); ``check`` raises on bad geometry."""
    w, h = size
    d = pixel_direction_camera(pts[:, 0], pts[:, 1], w, h, hfov_deg) @ R.T  # world rays: base, top, tip
    if check:
        B, T = _ground(d[0], "base"), _ground(d[2], "tip")
    else:
        B, T = d[0] / -min(d[0][2], -1e-9), d[2] / -min(d[2][2], -1e-9)
    # the top: the point B + H z of the vertical through the base nearest the top's ray s * d_top
    A = np.stack([d[1], -np.array([0.0, 0.0, 1.0])], axis=1)
    (s, H), *_ = np.linalg.lstsq(A, B, rcond=None)
    if check:
        if s <= 0:
            raise InputError("shadow top: its ray does not pass the vertical through the base in front of the camera")
        if H <= 0:
            raise InputError("shadow top: the top lies below the base; click the base (the foot, on the ground) "
                             "first, then the top of the object")
    return (B - T) + np.array([0.0, 0.0, H]), float(H), float(np.linalg.norm((B - T)[:2])), B + [0.0, 0.0, H]


def _tangent_basis(v: np.ndarray) -> np.ndarray:
    """(3, 2): east-like and up-like unit vectors perpendicular to ``v`` (azimuth and elevation directions)."""
    z = np.array([0.0, 0.0, 1.0])
    e_az = np.cross(z, v)
    if np.linalg.norm(e_az) < 1e-9:
        e_az = np.array([1.0, 0.0, 0.0])
    e_az /= np.linalg.norm(e_az)
    e_el = np.cross(v, e_az)
    return np.stack([e_az, e_el / np.linalg.norm(e_el)], axis=1)


def sun_from_shadow(R_world_from_camera, clicks: ShadowClicks, click_px: float = DEFAULT_CLICK_PX,
                    floor_deg: float = MODEL_FLOOR_DEG) -> ShadowSun:
    """The sun (world frame) from one shadow's three clicks through the camera pose ``R_world_from_camera``.

    ``click_px`` is the standard deviation of each click coordinate in pixels; ``floor_deg`` is added in
    quadrature to the propagated angular uncertainty. Raises InputError for geometry that cannot be right."""
    R = check_rotation(R_world_from_camera)
    size = (int(clicks.image_size[0]), int(clicks.image_size[1]))
    if size[0] < 1 or size[1] < 1:
        raise InputError(f"shadow: the frame size {size} has no pixels")
    if not 1.0 < float(clicks.hfov_deg) < 179.0:
        raise InputError(f"shadow: hfov_deg {clicks.hfov_deg} is outside (1, 179) degrees")
    if not (0 <= click_px <= MAX_CLICK_PX):  # NaN fails too
        raise InputError(f"shadow: the click precision must be a number of pixels from 0 to {MAX_CLICK_PX:g}, "
                         f"got {click_px}")
    pts = np.stack([_point(clicks.base, "base", size), _point(clicks.top, "top", size),
                    _point(clicks.tip, "tip", size)])
    if np.linalg.norm(pts[0] - pts[2]) < MIN_SHADOW_PX:
        raise InputError(f"shadow: the base and the tip are the same point ({pts[0][0]:g}, {pts[0][1]:g}); the "
                         f"shadow needs a length (click its far end)")
    if np.linalg.norm(pts[0] - pts[1]) < MIN_SHADOW_PX:
        raise InputError("shadow: the base and the top are the same point; click the top of the object")
    v, H, L, top_point = _construct(R, pts, size, clicks.hfov_deg, check=True)
    sun = v / np.linalg.norm(v)
    # propagate the click noise: the Jacobian of the sun's tangent-plane angles w.r.t. the six coordinates
    E = _tangent_basis(sun)
    J = np.zeros((2, 6))
    step = 0.25
    for k in range(6):
        dp = np.zeros(6)
        dp[k] = step
        vp = _construct(R, pts + dp.reshape(3, 2), size, clicks.hfov_deg, check=False)[0]
        vm = _construct(R, pts - dp.reshape(3, 2), size, clicks.hfov_deg, check=False)[0]
        up, um = vp / np.linalg.norm(vp), vm / np.linalg.norm(vm)
        J[:, k] = E.T @ (up - um) / (2 * step)
    C = click_px**2 * J @ J.T  # (2, 2) in rad^2: azimuth-like and elevation-like tangent directions
    floor = np.radians(floor_deg) ** 2
    sd_az = float(np.degrees(np.sqrt(C[0, 0] + floor)))
    sd_el = float(np.degrees(np.sqrt(C[1, 1] + floor)))
    sigma = float(np.degrees(np.sqrt(np.trace(C) / 2 + floor)))
    el, az = elevation_azimuth(sun)
    cos_el = max(float(np.cos(np.radians(el))), 1e-6)
    miss = float(np.linalg.norm(project_point(R, top_point, size, clicks.hfov_deg) - pts[1]))
    return ShadowSun(sun, sigma, float(el), float(az), sd_el, min(sd_az / cos_el, 180.0), H, L / H,
                     clicks.frame, float(np.degrees(np.sqrt(np.trace(C) / 2))), float(floor_deg), miss)


def combine_shadows(suns: list[ShadowSun]) -> tuple[np.ndarray, float, list[str]]:
    """(sun_world, sigma_deg, notes) of several shadows: the product of their von Mises-Fisher likelihoods by
    their click precision (precision-weighted mean direction), with the model floor added once afterwards (an
    uneven ground or a wrong pose is shared by every shadow of a scene, so it does not shrink with their
    number). A pair further apart than ``DISAGREE_SIGMAS`` times their combined width is named, and so is a
    top clicked off the vertical through its base."""
    if not suns:
        raise ValueError("combine_shadows: no shadow")
    clicks = np.array([max(s.clicks_sigma_deg, 0.05) for s in suns])
    kappas = 1.0 / np.radians(clicks) ** 2
    m = sum(k * s.sun_world for k, s in zip(kappas, suns))
    sun = m / np.linalg.norm(m)
    floor = max(s.floor_deg for s in suns)
    sigma = float(np.sqrt(np.degrees(1.0 / np.sqrt(kappas.sum())) ** 2 + floor**2))
    notes = []
    for i, s in enumerate(suns):
        if s.top_miss_px > TOP_MISS_PX:
            notes.append(f"shadow {i + 1}: the top lies {s.top_miss_px:.0f} px off the vertical through its base "
                         f"(a leaning object, or a camera pose that is off)")
    for i in range(len(suns)):
        for j in range(i + 1, len(suns)):
            a, b = suns[i], suns[j]
            ang = float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a.sun_world, b.sun_world)),
                                              a.sun_world @ b.sun_world)))
            if ang > DISAGREE_SIGMAS * np.hypot(a.sigma_deg, b.sigma_deg):
                notes.append(f"shadows {i + 1} and {j + 1} disagree by {ang:.0f} deg (a leaning object, uneven "
                             f"ground or a misplaced click)")
    return sun, sigma, notes


def shadow_cue(suns: list[ShadowSun]):
    """The fusion's ``shadow`` cue (:class:`estimator.core.cues.Cue`) from one or more shadows."""
    from .cues import Cue, vmf_loglik

    sun, sigma, notes = combine_shadows(suns)
    loglik = vmf_loglik(sun, sigma)

    return Cue("shadow", True, sun, sigma, {"shadows": [s.as_json() for s in suns], "count": len(suns),
                                            "disagreements": notes}, loglik)


def project_point(R_world_from_camera, point_world, image_size: tuple[int, int], hfov_deg: float) -> np.ndarray:
    """Pixel (x, y) of a world point seen from a camera at the origin (the inverse of the click rays)."""
    R = check_rotation(R_world_from_camera)
    w, h = image_size
    c = R.T @ np.asarray(point_world, dtype=np.float64)
    if c[2] >= 0:
        raise InputError("project_point: the point lies behind the camera")
    f = 0.5 * w / np.tan(np.radians(hfov_deg) / 2)
    return np.array([w / 2 + f * c[0] / -c[2], h / 2 - f * c[1] / -c[2]])


@dataclass(frozen=True)
class ShadowSpec:
    """A shadow as the command line gives it: the frame (its image name or index) and the three points."""

    frame: str
    base: tuple[float, float]
    top: tuple[float, float]
    tip: tuple[float, float]


def parse_shadow_spec(text: str) -> ShadowSpec:
    """``FRAME:BX,BY:TX,TY:SX,SY`` (base, top, shadow tip; pixels, origin top-left, y down). FRAME may itself
    hold colons (a path); the last three fields are the points."""
    parts = str(text).rsplit(":", 3)
    if len(parts) != 4 or not parts[0]:
        raise InputError(f"--shadow: {text!r} is not FRAME:BX,BY:TX,TY:SX,SY (the frame, then base, top and "
                         f"shadow tip in pixels)")
    pts = []
    for name, field_ in zip(("base", "top", "tip"), parts[1:]):
        xy = field_.split(",")
        try:
            if len(xy) != 2:
                raise ValueError
            p = (float(xy[0]), float(xy[1]))
        except ValueError:
            raise InputError(f"--shadow: the {name} {field_!r} in {text!r} is not X,Y in pixels") from None
        if not all(np.isfinite(p)):
            raise InputError(f"--shadow: the {name} {field_!r} in {text!r} is not finite")
        pts.append(p)
    return ShadowSpec(parts[0], *pts)


def frame_index(names: list[str], frame: str) -> int:
    """Index of ``frame`` (an image name as the footage names it, its base name, or an index) in ``names``."""
    from pathlib import PurePath

    if frame in names:
        return names.index(frame)
    base = [i for i, n in enumerate(names) if PurePath(n).name == frame or n.endswith("/" + frame)]
    if len(base) == 1:
        return base[0]
    if len(base) > 1:
        raise InputError(f"--shadow: frame {frame!r} names {len(base)} frames; give its path as in poses.json")
    try:
        i = int(frame)
    except ValueError:
        raise InputError(f"--shadow: no frame {frame!r} among the {len(names)} frames read (e.g. "
                         f"{names[0]!r}; --max-frames or an unreadable file may have left it out); give its image "
                         f"name as in poses.json, or its index") from None
    if not 0 <= i < len(names):
        raise InputError(f"--shadow: frame index {i} is outside the {len(names)} frames read (0 to "
                         f"{len(names) - 1})")
    return i


def footage_shadows(footage, specs: list[ShadowSpec], poses, click_px: float = DEFAULT_CLICK_PX) -> list[ShadowSun]:
    """Each spec read on its frame of ``footage`` (its full-size frame size and field of view) through
    ``poses`` (the poses the cues read the footage with)."""
    out = []
    for spec in specs:
        i = frame_index(list(footage.names), spec.frame)
        sizes = getattr(footage, "original_sizes", None) or [(f.shape[1], f.shape[0]) for f in footage.frames]
        clicks = ShadowClicks(spec.base, spec.top, spec.tip, tuple(sizes[i]), float(footage.hfovs[i]),
                              footage.names[i])
        try:
            out.append(sun_from_shadow(poses[i], clicks, click_px))
        except InputError as exc:
            text = str(exc).removeprefix("shadow ").removeprefix("shadow: ")
            raise InputError(f"--shadow on {footage.names[i]}: {text}") from exc
    return out
