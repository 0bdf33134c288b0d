"""Frames, poses and field of view from a Blender movie clip (main thread only: this touches bpy data)."""

import math
import os
import re

import bpy
import numpy as np

from .estimator.core.crops import resize_to_width, srgb_encode
from .estimator.core.errors import InputError


class ClipFootage:
    """Duck-types :class:`estimator.footage.Footage` for :func:`estimator.core.four_stage.estimate_sequence`."""

    def __init__(self, frames, names, poses, hfovs, static, frame_numbers):
        self.frames, self.names, self.poses, self.hfovs = frames, names, poses, hfovs
        self.static, self.frame_numbers = static, frame_numbers


def resolve_clip(context, clip_name: str = ""):
    if clip_name:
        clip = bpy.data.movieclips.get(clip_name)
        if clip is None:
            raise InputError(f"no movie clip named '{clip_name}'")
        return clip
    clip = context.scene.active_clip
    if clip is None:
        raise InputError("no movie clip: set the scene's active clip or choose one in the Sunlit panel")
    return clip


def sample_frame_numbers(clip, count: int, start: int = 0, end: int = 0) -> list:
    first = clip.frame_start
    last = clip.frame_start + clip.frame_duration - 1
    lo = start or first
    hi = end or last
    if lo < first or hi > last or lo > hi:
        raise InputError(f"frame range {lo}-{hi} lies outside the clip's frames {first}-{last}")
    n = hi - lo + 1
    if n < count:
        raise InputError(f"the clip has {n} frames in range {lo}-{hi}, fewer than the {count} asked for")
    return sorted({int(round(x)) for x in np.linspace(lo, hi, count)})


def _frame_path(clip, frame: int) -> str:
    """Path of ``frame`` in an image-sequence clip: the number in the file name shifts with the frame."""
    path = bpy.path.abspath(clip.filepath)
    if clip.source != "SEQUENCE":
        return path
    d, name = os.path.split(path)
    m = list(re.finditer(r"\d+", name))
    if not m:
        return path
    m = m[-1]
    number = int(m.group()) + (frame - clip.frame_start)
    return os.path.join(d, name[:m.start()] + str(number).zfill(len(m.group())) + name[m.end():])


def read_frame(clip, frame: int, work_width: int) -> np.ndarray:
    """Frame ``frame`` of the clip as uint8 sRGB (H, W, 3), row 0 at the top, downscaled to ``work_width``."""
    if clip.source == "MOVIE":
        return _movie_frame(clip, frame, work_width)
    path = _frame_path(clip, frame)
    if not os.path.isfile(path):
        raise InputError(f"frame {frame} of '{clip.name}' is missing: {path}")
    try:
        img = bpy.data.images.load(path, check_existing=False)
    except RuntimeError as exc:
        raise InputError(f"frame {frame} of '{clip.name}' is unreadable: {path} ({exc})") from exc
    try:
        w, h = img.size
        if w == 0 or h == 0:
            raise InputError(f"frame {frame} of '{clip.name}' is unreadable: {path}")
        px = np.empty(w * h * img.channels, dtype=np.float32)
        img.pixels.foreach_get(px)
        px = px.reshape(h, w, img.channels)[::-1, :, :3]
        if img.is_float:  # linear scene-referred plate: encode as sRGB for the network
            px = srgb_encode(px)
        u8 = np.clip(np.round(px * 255.0), 0, 255).astype(np.uint8)
    finally:
        bpy.data.images.remove(img)
    return resize_to_width(np.ascontiguousarray(u8), work_width)


_VIDEO_INFO: dict = {}


def _movie_frame(clip, frame: int, work_width: int) -> np.ndarray:
    """Frame ``frame`` of a movie clip, decoded by the bundled ffmpeg (imageio-ffmpeg) by seeking to it, as
    ``sunlit estimate`` reads a video file: the same pixels."""
    from .estimator.core.video import ffmpeg_message, video_frame, video_info

    path = bpy.path.abspath(clip.filepath)
    key = (path, os.path.getmtime(path) if os.path.isfile(path) else 0.0)
    if key not in _VIDEO_INFO:
        _VIDEO_INFO[key] = video_info(path)
    info = _VIDEO_INFO[key]
    index = frame - clip.frame_start + clip.frame_offset
    try:
        fr = video_frame(path, index, info.fps, work_width)
    except Exception as exc:  # ffmpeg's own errors: one line
        raise InputError(f"frame {frame} of '{clip.name}' is unreadable: {ffmpeg_message(exc)}") from exc
    if fr is None:
        raise InputError(f"frame {frame} of '{clip.name}' lies past the end of {os.path.basename(path)}")
    return fr


def fill_place_time(clip, props) -> bool:
    """Latitude, longitude and time from a movie file's metadata (phones record them), where it has them."""
    if clip.source != "MOVIE":
        return False
    from .estimator.core.video import video_metadata

    meta = video_metadata(bpy.path.abspath(clip.filepath))
    if "creation_time" in meta:
        props.time_text = meta["creation_time"]
    if "latitude" in meta:
        props.latitude, props.longitude = meta["latitude"], meta["longitude"]
    return bool(meta)


def clip_hfov_deg(clip, scene) -> float:
    cam = clip.tracking.camera
    if cam.focal_length > 0 and cam.sensor_width > 0:
        return math.degrees(2 * math.atan(cam.sensor_width / (2 * cam.focal_length)))
    if scene.camera is not None:
        return math.degrees(scene.camera.data.angle_x)
    raise InputError("no field of view: set the clip's camera focal length and sensor, or add a scene camera")


def _rotation(m) -> np.ndarray:
    R = np.array([[m[i][j] for j in range(3)] for i in range(3)], dtype=np.float64)
    R /= np.linalg.norm(R, axis=0, keepdims=True)  # drop scale
    return R


def _camera_is_animated(cam) -> bool:
    anim = cam.animation_data
    return bool((anim and anim.action) or _solver_constraint(cam))


def _solver_constraint(cam):
    return next((c for c in cam.constraints if c.type == "CAMERA_SOLVER" and not c.mute), None)


def own_matrix(cam):
    """The camera object's transform without its constraints: what the Camera Solver constraint multiplies the
    solved camera by (Set Floor, Set Origin and Set Axis change this transform, not the reconstruction)."""
    m = cam.matrix_basis
    if cam.parent is not None:
        m = cam.parent.matrix_world @ cam.matrix_parent_inverse @ m
    return m


def scene_to_clip_frame(clip, frame: int) -> int:
    """The clip's own frame number (1 = its first frame, as the tracking data counts) of scene frame ``frame``."""
    return int(frame) - int(clip.frame_start) + 1


def frame_poses(context, clip, frames: list):
    """(poses, static, source) for scene frames ``frames``. Priority: an animated or solver-constrained scene
    camera (its evaluated orientation), then the clip's solved reconstruction combined with the scene
    camera's own transform (as the Camera Solver constraint does), then the static scene camera (or
    identity). ``source`` names where the poses came from."""
    scene = context.scene
    cam = scene.camera
    if cam is not None and _camera_is_animated(cam):
        current = scene.frame_current
        poses = []
        try:
            for f in frames:
                scene.frame_set(f)
                poses.append(_rotation(cam.matrix_world))
        finally:
            scene.frame_set(current)
        solver = _solver_constraint(cam)
        return poses, False, ("camera solve (Camera Solver constraint)" if solver else "scene camera animation")
    rec = clip.tracking.reconstruction
    if rec.is_valid and len(rec.cameras):
        by_frame = {c.frame: c.matrix for c in rec.cameras}
        want = [scene_to_clip_frame(clip, f) for f in frames]
        missing = [f for f, c in zip(frames, want) if c not in by_frame]
        if missing:
            solved = sorted(by_frame)
            lo, hi = solved[0] + clip.frame_start - 1, solved[-1] + clip.frame_start - 1
            raise InputError(f"the camera solve lacks scene frames {missing[:5]} (it covers scene frames {lo}-{hi}); "
                             f"pick a range inside the solve")
        own = _rotation(own_matrix(cam)) if cam is not None else np.eye(3)
        return ([own @ _rotation(by_frame[c]) for c in want], False,
                "camera solve (reconstruction" + (" with the scene camera's transform)" if cam is not None else ")"))
    R = _rotation(cam.matrix_world) if cam is not None else np.eye(3)
    return [R] * len(frames), True, "static camera"


def frame_name(clip, frame: int) -> str:
    if clip.source == "MOVIE":
        return f"{os.path.basename(clip.filepath)}#{frame - clip.frame_start + clip.frame_offset}"
    return os.path.basename(_frame_path(clip, frame))
