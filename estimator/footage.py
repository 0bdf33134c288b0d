"""Reading footage for ``sunlit estimate``: a folder of frames, one image, or a video file, with camera poses
from a ``poses.json`` (docs/formats.md) or a static camera.

Frames are decoded at a reduced size and downscaled straight away to the working width, so large frames are
never held in memory at full size; a video decodes only its sampled frames. Unreadable or truncated frames are
skipped and named. With poses, PATH and the poses file must describe the same frames.
"""

from __future__ import annotations

import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from .core.crops import WORK_WIDTH, resize_to_width
from .core.errors import InputError
from .core.geometry import check_rotation
from .core.video import ffmpeg_message, video_frame, video_info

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


# Frames above this many megapixels are refused (environment variable SUNLIT_MAX_MEGAPIXELS overrides it);
# below it they are reduced while decoding.
MAX_MEGAPIXELS = 200.0
PROGRESS_FRAMES = 16  # a video read shows a progress bar from this many sampled frames on


def max_megapixels() -> float:
    try:
        return float(os.environ.get("SUNLIT_MAX_MEGAPIXELS", MAX_MEGAPIXELS))
    except ValueError:
        return MAX_MEGAPIXELS


def read_image(path: Path, work_width: int) -> tuple[np.ndarray, tuple[int, int]]:
    """Decode one image as RGB uint8 at most ``work_width`` wide, as a viewer shows it (EXIF orientation
    applied). JPEGs decode at a reduced scale (draft mode) and other formats are reduced by an integer factor
    before they become arrays, so memory stays near the decoded file's own size. Frames above
    :data:`MAX_MEGAPIXELS` are refused. Raises InputError if unreadable."""
    import warnings

    from PIL import ImageOps

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            saved = Image.MAX_IMAGE_PIXELS
            Image.MAX_IMAGE_PIXELS = None  # our own ceiling below, with a message that says what to do
            try:
                with Image.open(path) as im:
                    size = im.size
                    mp = size[0] * size[1] / 1e6
                    ceiling = max_megapixels()
                    if mp > ceiling:
                        raise InputError(f"{path.name}: {size[0]}x{size[1]} pixels ({mp:.1f} MP) is above the "
                                         f"{ceiling:g} MP ceiling for footage frames; scale it down first")
                    if im.format == "JPEG" and im.size[0] > 2 * work_width:
                        im.draft("RGB", (2 * work_width, int(im.size[1] * 2 * work_width / im.size[0])))
                    im = ImageOps.exif_transpose(im)
                    factor = im.size[0] // (2 * work_width)
                    if factor >= 2:
                        im = im.reduce(factor)
                    im = im.convert("RGB")
                    im.load()
                    arr = np.asarray(im)
            finally:
                Image.MAX_IMAGE_PIXELS = saved
    except InputError:
        raise
    except (OSError, UnidentifiedImageError, SyntaxError, ValueError) as exc:
        raise InputError(f"{path.name}: unreadable image ({exc})") from exc
    return resize_to_width(arr, work_width), size


def video_frame_indices(n_frames: int, max_frames: int) -> np.ndarray:
    return np.unique(np.linspace(0, n_frames - 1, min(max_frames, n_frames)).round().astype(int))


def _read_video(path: Path, work_width: int, max_frames: int, warn=print) -> tuple[list[np.ndarray], list[str], list]:
    """The sampled frames only: ``max_frames`` times spread over the clip, each reached by seeking (so a long
    clip costs what its sampled frames cost), with a progress bar for many frames. ffmpeg applies the
    container's rotation flag, and a variable frame rate is read at the times a player would show them."""
    from tqdm import tqdm

    info = video_info(path)
    pick = video_frame_indices(info.frames, max_frames)
    frames, names = [], []
    for i in tqdm(pick, desc=f"reading {path.name}", unit="frame", disable=len(pick) < PROGRESS_FRAMES,
                  leave=False):
        try:
            fr = video_frame(path, int(i), info.fps, work_width)
        except Exception as exc:
            warn(f"warning: skipping {path.name}#{i}: {ffmpeg_message(exc)}")
            continue
        if fr is None:  # past the real end: the container's duration overstated the clip
            continue
        frames.append(fr)
        names.append(f"{path.name}#{int(i)}")
    if not frames:
        raise InputError(f"{path}: the video has no readable frames")
    return frames, names, [None] * len(frames)


def _images_under(folder: Path) -> set[Path]:
    return {p.resolve() for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in IMAGE_EXTS}


def _match_poses(path: Path, poses: Path, files: list[Path], allow_unposed: bool, warn) -> None:
    """PATH and the poses file must describe the same frames: every frame the poses file names lies under
    PATH (or is PATH, for one image), and PATH holds no frame without a pose unless ``allow_unposed``."""
    named = [f.resolve() for f in files]
    if path.is_file():
        if len(named) != 1 or named[0] != path.resolve():
            raise InputError(f"--poses: {poses} names {len(named)} frame(s) in {poses.parent}, not the file "
                             f"{path}; give the folder of those frames as PATH")
        return
    root = path.resolve()
    outside = [f for f in named if root not in f.parents]
    if outside:
        raise InputError(f"--poses: {poses} names frames outside {path} (e.g. {outside[0]}); PATH and the poses "
                         f"file must describe the same frames")
    unposed = sorted(_images_under(path) - set(named))
    if unposed:
        if not allow_unposed:
            raise InputError(f"--poses: {path} holds {len(unposed)} frame(s) that {poses.name} gives no pose "
                             f"(e.g. {unposed[0].name}); {len(named)} have one. Pass --allow-unposed to use "
                             f"only the posed frames")
        warn(f"warning: using the {len(named)} posed frame(s); dropping {len(unposed)} frame(s) without a pose "
             f"(e.g. {unposed[0].name})")


def load_footage(path: str | Path, poses: str | Path | None = None, hfov_deg: float | None = None,
                 work_width: int = WORK_WIDTH, max_frames: int = 64, warn=print, allow_unposed: bool = False) -> Footage:
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    if int(max_frames) < 1:
        raise InputError(f"--max-frames: must be at least 1, got {max_frames}")
    skipped: list[tuple[str, str]] = []
    if poses:
        entries, hfovs, poses_dir = _read_poses(Path(poses), hfov_deg)
        files = [poses_dir / e["image"] for e in entries]
        Rs = [e["R"] for e in entries]
        missing = [str(f) for f in files if not f.exists()]
        if missing:
            raise InputError(f"--poses: {Path(poses).name} does not match the frames: missing {missing[:3]}"
                             + (f" and {len(missing) - 3} more" if len(missing) > 3 else ""))
        _match_poses(path, Path(poses), files, allow_unposed, warn)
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
            hf = _need_hfov(hfov_deg)
            frames, names, _ = _read_video(path, work_width, max_frames, warn)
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
            files = [files[i] for i in video_frame_indices(len(files), max_frames)]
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
        raise InputError(f"{path}: no frame could be read ({len(skipped)} tried; the first: {skipped[0][1]})"
                         if skipped else f"{path}: no frame could be read")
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
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"--poses: {path} is not valid JSON ({exc})") from exc
    if not isinstance(data, dict) or not isinstance(data.get("frames"), list) or not data["frames"]:
        raise InputError(f"--poses: {path} needs a non-empty 'frames' list")
    top = data.get("hfov_deg")
    if top is not None and hfov_override is None:
        top = _valid_hfov(top, f"--poses: {path.name} hfov_deg")
    entries, hfovs = [], []
    for i, fr in enumerate(data["frames"]):
        where = f"--poses: {path.name} frame {i}"
        if not isinstance(fr, dict) or "image" not in fr or "R_world_from_camera" not in fr:
            raise InputError(f"{where}: needs 'image' and 'R_world_from_camera'")
        try:
            R = check_rotation(fr["R_world_from_camera"], "R_world_from_camera")
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from exc
        except (TypeError, ValueError) as exc:
            raise InputError(f"{where}: R_world_from_camera is not a 3x3 rotation ({exc})") from exc
        if hfov_override is not None:
            h = hfov_override
        elif "hfov_deg" in fr:
            h = _valid_hfov(fr["hfov_deg"], f"{where} hfov_deg")
        elif top is not None:
            h = top
        else:
            raise InputError(f"--poses: {path.name}: missing hfov_deg (set it at the top level, per frame, or "
                             f"pass --hfov)")
        hfovs.append(_valid_hfov(h, "--hfov" if hfov_override is not None else where))
        entries.append({"image": fr["image"], "R": R})
    return entries, hfovs, path.parent


def eprint(msg: str) -> None:
    print(msg, file=sys.stderr)
