"""Reading footage for ``sunlit estimate``: a folder of frames, one image, or a video file, with camera poses
from a ``poses.json`` (shared/contracts.md) or a static camera.

Frames are decoded once and downscaled straight away to the working width, so very large frames are never
held in memory at full size more than once. Unreadable or truncated frames are skipped and named.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from .crops import resize_to_width
from .errors import InputError
from .geometry import check_rotation

IMAGE_EXTS = {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".webp"}
VIDEO_EXTS = {".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg"}


@dataclass
class Footage:
    frames: list[np.ndarray]  # uint8 (H, W, 3), downscaled to the working width
    names: list[str]
    poses: list[np.ndarray]  # R_world_from_camera per frame
    hfovs: list[float]
    static: bool
    skipped: list[tuple[str, str]] = field(default_factory=list)
    original_sizes: list[tuple[int, int]] = field(default_factory=list)


def read_image(path: Path, work_width: int) -> tuple[np.ndarray, tuple[int, int]]:
    """Decode one image as RGB uint8 at most ``work_width`` wide. Raises InputError if unreadable."""
    try:
        with Image.open(path) as im:
            size = im.size
            if im.format == "JPEG" and im.size[0] > 2 * work_width:
                im.draft("RGB", (work_width, int(im.size[1] * work_width / im.size[0])))
            im = im.convert("RGB")
            im.load()
            arr = np.asarray(im)
    except (OSError, UnidentifiedImageError, SyntaxError, ValueError) as exc:
        raise InputError(f"{path.name}: unreadable image ({exc})") from exc
    return resize_to_width(arr, work_width), size


def _read_video(path: Path, work_width: int, max_frames: int) -> tuple[list[np.ndarray], list[str], list]:
    import imageio.v3 as iio

    try:
        frames = []
        for i, fr in enumerate(iio.imiter(path, plugin="FFMPEG")):
            frames.append((i, resize_to_width(np.asarray(fr)[..., :3], work_width)))
    except Exception as exc:  # imageio raises a variety of errors for broken files
        raise InputError(f"{path}: cannot read video ({exc})") from exc
    if not frames:
        raise InputError(f"{path}: the video has no frames")
    pick = np.unique(np.linspace(0, len(frames) - 1, min(max_frames, len(frames))).round().astype(int))
    return [frames[i][1] for i in pick], [f"{path.name}#{frames[i][0]}" for i in pick], [None] * len(pick)


def load_footage(path: str | Path, poses: str | Path | None = None, hfov_deg: float | None = None,
                 work_width: int = 160, max_frames: int = 64, warn=print) -> Footage:
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    skipped: list[tuple[str, str]] = []
    if poses:
        entries, hfovs, poses_dir = _read_poses(Path(poses), hfov_deg)
        files = [poses_dir / e["image"] for e in entries]
        Rs = [e["R"] for e in entries]
        if path.is_dir() and path.resolve() != poses_dir.resolve():
            names_here = {p.name for p in path.iterdir() if p.suffix.lower() in IMAGE_EXTS}
            if names_here and not {f.name for f in files} & names_here:
                raise InputError(f"--poses: {poses} names none of the frames in {path}")
        missing = [str(f) for f in files if not f.exists()]
        if missing:
            raise InputError(f"--poses: the poses file does not match the frames: missing {missing[:3]}"
                             + (f" and {len(missing) - 3} more" if len(missing) > 3 else ""))
        static = False
    else:
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTS)
            others = [p.name for p in path.iterdir() if p.is_file() and p.suffix.lower() not in IMAGE_EXTS]
            if not files:
                what = f"only non-image files ({', '.join(others[:3])}...)" if others else "nothing"
                raise InputError(f"{path}: the folder holds {what}; expected frames ({', '.join(sorted(IMAGE_EXTS))})")
            if others:
                warn(f"warning: ignoring {len(others)} non-image file(s) in {path}: {', '.join(others[:3])}")
        elif path.suffix.lower() in VIDEO_EXTS:
            frames, names, _ = _read_video(path, work_width, max_frames)
            hf = _need_hfov(hfov_deg)
            warn("warning: no --poses given: the camera is taken as static and the world frame is the "
                 "first frame's camera frame")
            eye = np.eye(3)
            return Footage(frames, names, [eye] * len(frames), [hf] * len(frames), True, [],
                           [(f.shape[1], f.shape[0]) for f in frames])
        elif path.suffix.lower() in IMAGE_EXTS:
            files = [path]
        else:
            raise InputError(f"{path}: not an image ({', '.join(sorted(IMAGE_EXTS))}), a video "
                             f"({', '.join(sorted(VIDEO_EXTS))}) or a folder of frames")
        if len(files) > max_frames:
            files = [files[i] for i in np.unique(np.linspace(0, len(files) - 1, max_frames).round().astype(int))]
        hf = _need_hfov(hfov_deg)
        Rs = [np.eye(3)] * len(files)
        hfovs = [hf] * len(files)
        static = True
        warn("warning: no --poses given: the camera is taken as static and the world frame is the first "
             "frame's camera frame")
    frames, names, keep_R, keep_h, sizes = [], [], [], [], []
    for f, R, h in zip(files, Rs, hfovs):
        try:
            img, size = read_image(f, work_width)
        except InputError as exc:
            skipped.append((f.name, str(exc)))
            warn(f"warning: skipping frame {exc}")
            continue
        frames.append(img)
        names.append(str(f.relative_to(Path(poses).parent)) if poses else f.name)
        keep_R.append(R)
        keep_h.append(h)
        sizes.append(size)
    if not frames:
        raise InputError(f"{path}: no frame could be read ({len(skipped)} tried)")
    return Footage(frames, names, keep_R, keep_h, static, skipped, sizes)


def _need_hfov(hfov_deg) -> float:
    if hfov_deg is None:
        raise InputError("missing hfov_deg: pass --hfov DEG (or give a poses.json with hfov_deg)")
    return _valid_hfov(hfov_deg, "--hfov")


def _valid_hfov(v, where) -> float:
    try:
        v = float(v)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}: hfov_deg {v!r} is not a number") from exc
    if not 1.0 < v < 179.0:
        raise InputError(f"{where}: hfov_deg {v} is outside (1, 179) degrees")
    return v


def _read_poses(path: Path, hfov_override: float | None):
    if not path.is_file():
        raise InputError(f"--poses: {path} does not exist")
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"--poses: {path} is not valid JSON ({exc})") from exc
    if not isinstance(data, dict) or not isinstance(data.get("frames"), list) or not data["frames"]:
        raise InputError(f"--poses: {path} needs a non-empty 'frames' list")
    top = data.get("hfov_deg")
    entries, hfovs = [], []
    for i, fr in enumerate(data["frames"]):
        where = f"--poses: {path.name} frame {i}"
        if not isinstance(fr, dict) or "image" not in fr or "R_world_from_camera" not in fr:
            raise InputError(f"{where}: needs 'image' and 'R_world_from_camera'")
        try:
            R = check_rotation(fr["R_world_from_camera"], f"{where} R_world_from_camera")
        except (TypeError, ValueError) as exc:
            raise InputError(f"{where}: R_world_from_camera is not a 3x3 rotation ({exc})") from exc
        h = hfov_override if hfov_override is not None else fr.get("hfov_deg", top)
        if h is None:
            raise InputError(f"{where}: missing hfov_deg (set it at the top level, per frame, or pass --hfov)")
        hfovs.append(_valid_hfov(h, where))
        entries.append({"image": fr["image"], "R": R})
    return entries, hfovs, path.parent


def eprint(msg: str) -> None:
    print(msg, file=sys.stderr)
