"""Footage-like sequences cut from an equirectangular panorama (Sec. 4.3.2): one field of view for the whole
sequence, random yaws, pitch near the horizon, and one camera (pipeline parameters) for all frames, each frame
with its own sensor noise. Used to evaluate on held-back panoramas and to train the end-to-end model."""

from __future__ import annotations

import numpy as np

from .core.crops import perspective_from_equirect
from .core.geometry import camera_pose


def cut_sequence(pano: np.ndarray, rng: np.random.Generator, frames: int, size: tuple[int, int],
                 hfov_range=(50.0, 80.0), pitch_range=(-10.0, 10.0), roll_range=(-2.0, 2.0), pipeline=None,
                 yaw_span_deg: tuple[float, float] | None = None):
    """``frames`` uint8 views of ``size`` (width, height) of a linear panorama; returns (images, poses, hfov).

    Yaws are independent and uniform over the circle, or, with ``yaw_span_deg = (lo, hi)``, drawn within an
    arc of random width in [lo, hi] degrees, in order, like a camera that pans or drives."""
    from estimator.core.camera_pipeline import apply, sample_params

    from .core.camera_pipeline import PipelineConfig

    hfov = float(rng.uniform(*hfov_range))
    params = sample_params(pipeline or PipelineConfig(), rng)
    if yaw_span_deg is None:
        yaws = None
    else:
        span = float(rng.uniform(*yaw_span_deg))
        yaws = float(rng.uniform(0, 360)) + np.sort(rng.uniform(0, span, frames))
    imgs, poses = [], []
    for k in range(frames):
        yaw = float(rng.uniform(0, 360)) if yaws is None else float(yaws[k])
        R = camera_pose(yaw, float(rng.uniform(*pitch_range)), float(rng.uniform(*roll_range)))
        lin = perspective_from_equirect(pano, R, hfov, *size)
        imgs.append(apply(lin, {**params, "noise_seed": int(rng.integers(2**31))}))
        poses.append(R)
    return imgs, poses, hfov


PATH_KINDS = ("random", "pan", "static")
PAN_SPAN_DEG = (50.0, 100.0)  # a continuous pan's arc, in order, evenly stepped (6-14 deg apart over 8 frames)


def sun_in_frame(R_world_from_camera, sun_world, hfov_deg: float, aspect: float, margin: float = 1.0) -> bool:
    """Whether the sun's centre projects inside the frame (within ``margin`` of its half-widths) of a camera."""
    v = np.asarray(R_world_from_camera).T @ np.asarray(sun_world, dtype=np.float64)
    if v[2] >= -1e-6:  # behind the camera (it looks along -Z)
        return False
    tx = np.tan(np.radians(hfov_deg) / 2)
    return bool(abs(v[0] / -v[2]) <= margin * tx and abs(v[1] / -v[2]) <= margin * tx / aspect)


def path_poses(kind: str, rng: np.random.Generator, frames: int, hfov_deg: float, aspect: float, sun_world=None,
               sun_in_view: bool | None = None, pitch_range=(-5.0, 12.0), roll_range=(-2.0, 2.0),
               tries: int = 200) -> tuple[list[np.ndarray], bool]:
    """Camera poses of one footage kind, and whether any frame sees the sun.

    ``random``: independent headings around the whole circle (Sec. 4.3.2). ``pan``: one continuous pan over
    :data:`PAN_SPAN_DEG`, evenly stepped with a little jitter, the tilt drifting by at most a degree or two.
    ``static``: one locked-off view repeated. For ``pan`` and ``static``, ``sun_in_view`` (with ``sun_world``)
    asks for footage whose frames do (or do not) see the sun: a camera that shows the sun tilts up to it when it
    stands higher than the frame reaches, as a person filming it would."""
    if kind not in PATH_KINDS:
        raise ValueError(f"path kind: one of {', '.join(PATH_KINDS)}, got {kind!r}")
    vfov = float(np.degrees(2 * np.arctan(np.tan(np.radians(hfov_deg) / 2) / aspect)))
    best = None
    for _ in range(tries):
        pitch = float(rng.uniform(*pitch_range))
        roll = float(rng.uniform(*roll_range))
        if kind == "random":
            poses = [camera_pose(float(rng.uniform(0, 360)), float(rng.uniform(*pitch_range)),
                                 float(rng.uniform(*roll_range))) for _ in range(frames)]
        else:
            start = float(rng.uniform(0, 360))
            span = float(rng.uniform(*PAN_SPAN_DEG)) if kind == "pan" else 0.0
            if sun_in_view and sun_world is not None:  # aim at the sun: it falls somewhere in the frames
                from .core.geometry import elevation_azimuth

                el, az = (float(x) for x in elevation_azimuth(np.asarray(sun_world)))
                reach = pitch + 0.4 * vfov
                if el > reach:
                    pitch = min(el - float(rng.uniform(-0.3, 0.3)) * vfov, 60.0)
                start = az - float(rng.uniform(0.0, 1.0)) * span + float(rng.uniform(-0.35, 0.35)) * hfov_deg
            if kind == "static":
                poses = [camera_pose(start, pitch, roll)] * frames
            else:
                step = span / max(frames - 1, 1)
                yaws = start + step * np.arange(frames) + rng.uniform(-0.15, 0.15, frames) * step
                tilt = pitch + np.cumsum(rng.normal(0, 0.3, frames))
                poses = [camera_pose(float(y), float(p), roll) for y, p in zip(yaws, tilt)]
        seen = sun_world is not None and any(sun_in_frame(R, sun_world, hfov_deg, aspect) for R in poses)
        if sun_in_view is None or kind == "random" or seen == bool(sun_in_view):
            return poses, seen
        best = best or (poses, seen)
    return best  # the wish could not be met (a sun straight overhead): say so through ``seen``


def cut_path(pano: np.ndarray, rng: np.random.Generator, kind: str, frames: int, size: tuple[int, int], sun_world,
             sun_in_view: bool | None = None, hfov_range=(50.0, 80.0), pipeline=None, pitch_range=(-5.0, 12.0)):
    """``frames`` uint8 views of one footage kind (:func:`path_poses`) cut from a linear panorama, one camera
    pipeline for all, each frame with its own sensor noise. Returns (images, poses, hfov, sun seen)."""
    from .core.camera_pipeline import PipelineConfig, apply, sample_params
    from .core.crops import perspective_from_equirect

    hfov = float(rng.uniform(*hfov_range))
    params = sample_params(pipeline or PipelineConfig(), rng)
    poses, seen = path_poses(kind, rng, frames, hfov, size[0] / size[1], sun_world, sun_in_view, pitch_range)
    imgs, cache = [], {}
    for R in poses:
        key = R.tobytes()
        if key not in cache:
            cache[key] = perspective_from_equirect(pano, R, hfov, *size)
        imgs.append(apply(cache[key], {**params, "noise_seed": int(rng.integers(2**31))}))
    return imgs, poses, hfov, seen
