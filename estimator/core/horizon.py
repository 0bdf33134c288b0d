"""Which way is up, from the sky in the frames: a check and a refinement of an assumed vertical.

Poses estimated from the footage (or an unoriented camera solve) know how the cameras turned, not where the
vertical is; the estimators then take the average camera to be level. The sky says more: sky pixels lie
above the horizon. :func:`sky_mask` (without a pose) finds them, and for a candidate vertical the share of
them below the horizon (:func:`sky_below_share`) measures how wrong that vertical is; it cannot say how far
above the horizon the sky starts (trees and buildings hide the horizon), so the constraint is one-sided.
:func:`refine_vertical` therefore keeps the assumed vertical where the sky allows it, and otherwise tilts it
by the smallest angle that puts the sky above the horizon.
"""

from __future__ import annotations

import numpy as np

from .cues import frame_directions, sky_mask
from .geometry import rotation_angle_deg, rotation_between

BELOW_DEG = 1.0  # a sky pixel this far below the horizon counts against a vertical
MAX_BELOW_SHARE = 0.02  # a vertical is plausible when at most this share of the sky lies below the horizon
MAX_TILT_DEG = 30.0  # the search for a better vertical reaches this far from the assumed one
STEP_DEG = 1.0


def sky_directions(frames, poses, hfovs, per_frame: int = 400, seed: int = 0) -> np.ndarray:
    """World directions (N, 3) of sky pixels found without the pose (colour, smoothness, reaching the top of the
    frame), at most ``per_frame`` from each frame."""
    rng = np.random.default_rng(seed)
    out = []
    for f, R, h in zip(frames, poses, hfovs):
        m = sky_mask(f)
        if not m.any():
            continue
        d = frame_directions(m.shape, h, R)[m]
        if len(d) > per_frame:
            d = d[rng.choice(len(d), per_frame, replace=False)]
        out.append(d)
    return np.concatenate(out) if out else np.zeros((0, 3))


def sky_below_share(sky: np.ndarray, up: np.ndarray) -> float:
    """The share of sky directions below the horizon of the vertical ``up`` (by more than ``BELOW_DEG``)."""
    if len(sky) == 0:
        return 0.0
    return float(np.mean(sky @ np.asarray(up, dtype=np.float64) < -np.sin(np.radians(BELOW_DEG))))


def refine_vertical(sky: np.ndarray, up: np.ndarray, min_pixels: int = 200) -> tuple[np.ndarray, dict]:
    """(up', what was seen): ``up`` where the sky lies above its horizon, else the nearest vertical (within
    ``MAX_TILT_DEG``) that puts at most ``MAX_BELOW_SHARE`` of the sky below the horizon, else the least bad
    one. Too little sky leaves ``up`` as it is."""
    up = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
    before = sky_below_share(sky, up)
    info = {"sky_pixels": len(sky), "below_share_before": before, "tilt_deg": 0.0}
    if len(sky) < min_pixels or before <= MAX_BELOW_SHARE:
        info["below_share_after"] = before
        return up, info
    # candidates on rings around the assumed vertical, nearest first
    e1 = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    best, best_share = up, before
    for tilt in np.arange(STEP_DEG, MAX_TILT_DEG + 1e-9, STEP_DEG):
        t = np.radians(tilt)
        a = np.radians(np.arange(0.0, 360.0, max(STEP_DEG / max(np.sin(t), 1e-3), 2.0)))
        cands = np.cos(t) * up + np.sin(t) * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)
        shares = np.mean(sky @ cands.T < -np.sin(np.radians(BELOW_DEG)), axis=0)
        i = int(np.argmin(shares))
        if shares[i] < best_share:
            best, best_share = cands[i], float(shares[i])
        if best_share <= MAX_BELOW_SHARE:
            break
    info.update(below_share_after=best_share,
                tilt_deg=float(np.degrees(np.arccos(np.clip(best @ up, -1.0, 1.0)))))
    return best / np.linalg.norm(best), info


def leveling_rotation(up: np.ndarray) -> np.ndarray:
    """R_level_from_world taking ``up`` onto +Z."""
    return rotation_between(up, np.array([0.0, 0.0, 1.0]))


IMPLAUSIBLE_BELOW_SHARE = 0.1  # a world where this share of the sky lies below the horizon has no real vertical
IDENTITY_DEG = 1.0


def world_is_unoriented(poses, frames=None, hfovs=None, max_tilt_deg: float = 30.0) -> tuple[bool | None, str]:
    """(verdict, why) for the world frame of camera poses from a solve or an animation: True where it has no
    real vertical, False where it has, None where only the frames can tell (``frames`` not given).

    - a camera at the identity: the world is that camera's own frame (an unoriented solve: no floor set);
    - cameras leaning less than ``max_tilt_deg`` on average: oriented;
    - cameras leaning more: oriented if their sky lies above the horizon (a camera looking down), unoriented if
      it falls below (a solve whose camera object kept some other transform, e.g. Setup Tracking Scene
      without Set Floor)."""
    from .geometry import cameras_up

    for R in poses:
        if rotation_angle_deg(R) < IDENTITY_DEG:
            return True, "a camera sits at the identity: the world is the solve's own frame"
    tilt = float(np.degrees(np.arccos(np.clip(cameras_up(poses)[2], -1.0, 1.0))))
    if tilt <= max_tilt_deg:
        return False, f"the cameras lean {tilt:.0f}° on average"
    if frames is None:
        return None, f"the cameras lean {tilt:.0f}° on average"
    sky = sky_directions(frames, poses, hfovs)
    if len(sky) < 200:
        return False, f"the cameras lean {tilt:.0f}° on average, and too little sky is in view to doubt it"
    share = sky_below_share(sky, np.array([0.0, 0.0, 1.0]))
    if share > IMPLAUSIBLE_BELOW_SHARE:
        return True, f"the cameras lean {tilt:.0f}° on average and {100 * share:.0f} % of the sky falls below the horizon"
    return False, f"the cameras lean {tilt:.0f}° on average, and the sky stays above the horizon"
