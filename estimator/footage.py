"""Reading footage for ``sunlit estimate``: a folder of frames, one image, or a video file, with camera poses
from a ``poses.json`` (docs/formats.md) or a static camera.

Frames are decoded at a reduced size and downscaled straight away to the working width, so large frames are
never held in memory at full size; a video decodes only its sampled frames. Unreadable or truncated frames are
skipped and named. With poses, PATH and the poses file must describe the same frames.
"""

from __future__ import annotations

import json
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from .core.crops import MIN_FRAME_SIDE_PX, WORK_WIDTH, resize_to_width
from .core.errors import InputError, one_line
from .core.geometry import check_rotation
from .core.video import ffmpeg_message, video_frame, video_info
from .registration import REGISTRATION_WIDTH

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
    # "given" (poses.json), "estimated from the footage" (estimator.registration) or "static (assumed)"
    pose_source: str = "given"
    registration: dict | None = None  # what the pose estimate saw, pair by pair
    # estimated poses are leveled (the average camera taken as level) for the estimators, whose cues and
    # positional encoding need a vertical; the answer goes back to the first frame's camera frame through this
    R_level_from_world: np.ndarray | None = None


# Frames above this many megapixels are refused (environment variable SUNLIT_MAX_MEGAPIXELS overrides it);
# below it they are reduced while decoding.
MAX_MEGAPIXELS = 200.0
PROGRESS_FRAMES = 16  # a video read shows a progress bar from this many sampled frames on


def max_megapixels() -> float:
    """The ceiling, from ``SUNLIT_MAX_MEGAPIXELS`` where it is set; InputError for a value that is not a positive
    number (once read as no setting at all, or as a ceiling that refuses every frame)."""
    text = os.environ.get("SUNLIT_MAX_MEGAPIXELS")
    if text is None:
        return MAX_MEGAPIXELS
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (0 < value < float("inf")):
        raise InputError(f"SUNLIT_MAX_MEGAPIXELS: must be a positive number of megapixels, got {text!r} "
                         f"(unset it for the default {MAX_MEGAPIXELS:g})")
    return value


def check_frame_side(name: str, size: tuple[int, int], shape: tuple[int, ...]) -> None:
    """Refuse a frame too small or too thin to read: at the working width (``shape``, as read) its shorter
    side must hold the smallest crop (:data:`estimator.core.crops.MIN_FRAME_SIDE_PX`). ``size``: the frame's
    own (width, height), which the message quotes."""
    h, w = shape[:2]
    if min(h, w) >= MIN_FRAME_SIDE_PX:
        return
    if (w, h) != tuple(size):
        raise InputError(f"{name}: {size[0]}x{size[1]} pixels is too thin to read: at the working width of "
                         f"{w} px it is {w}x{h}, and its shorter side needs at least {MIN_FRAME_SIDE_PX} px "
                         "(crop it nearer square)")
    raise InputError(f"{name}: {size[0]}x{size[1]} pixels is too small to read: its shorter side needs at "
                     f"least {MIN_FRAME_SIDE_PX} px")


def read_image(path: Path, work_width: int) -> tuple[np.ndarray, tuple[int, int]]:
    """Decode one image as RGB uint8 at most ``work_width`` wide, as a viewer shows it (EXIF orientation
    applied). JPEGs decode at a reduced scale (draft mode) and other formats are reduced by an integer factor
    before they become arrays, so memory stays near the decoded file's own size. Frames above
    :data:`MAX_MEGAPIXELS` are refused. Returns the array and the (width, height) the frame is shown at. Raises
    InputError if unreadable."""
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
                    if im.getexif().get(0x0112, 1) in (5, 6, 7, 8):  # shown turned by 90 degrees
                        size = size[::-1]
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
    for i in tqdm(pick, desc=f"reading {path.name}", unit="frame", leave=False,
                  disable=True if len(pick) < PROGRESS_FRAMES else None):  # None: only on a terminal
        try:
            fr = video_frame(path, int(i), info.fps, work_width)
        except Exception as exc:
            from .outputs import interrupted

            if interrupted():  # ffmpeg stopped by the same Ctrl-C: not a bad frame
                raise KeyboardInterrupt from exc
            warn(f"warning: skipping {path.name}#{i}: {ffmpeg_message(exc)}")
            continue
        if fr is None:  # past the real end: the container's duration overstated the clip
            continue
        if not frames:  # before the other frames are decoded; the size as shown (a rotation flag applied)
            turned = (info.size[0] >= info.size[1]) != (fr.shape[1] >= fr.shape[0])
            check_frame_side(path.name, info.size[::-1] if turned else info.size, fr.shape)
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
                 work_width: int = WORK_WIDTH, max_frames: int = 64, warn=print, allow_unposed: bool = False,
                 register: bool = True) -> Footage:
    """The frames of ``path`` with their poses: from ``poses`` (a poses.json), else estimated from the frames
    where the camera moved and ``register`` is on, else a static camera."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    if int(max_frames) < 1:
        raise InputError(f"--max-frames: must be at least 1, got {max_frames}")
    skipped: list[tuple[str, str]] = []
    one_hfov: list[Path] = []  # the frames that share one field of view (not their own hfov_deg): one size
    if poses:
        entries, hfovs, poses_dir = _read_poses(Path(poses), hfov_deg)
        files = [poses_dir / e["image"] for e in entries]
        videos = [f.name for f in files if Path(re.sub(r"#\d+$", "", f.name)).suffix.lower() in VIDEO_EXTS]  # v.mp4#3
        if videos:  # a pose is one frame's: a movie's frames have no file of their own to name
            raise InputError(f"--poses: {Path(poses).name} names a video ({videos[0]}); poses.json lists one image "
                             f"file per frame, so give the movie's frames as a folder of images (for example "
                             f"ffmpeg -i clip.mp4 frames/%04d.png), or the movie without --poses")
        Rs = [e["R"] for e in entries]
        missing = [f"{f} (a broken or looping symbolic link)" if f.is_symlink() else str(f)
                   for f in files if not f.exists()]
        if missing:
            raise InputError(f"--poses: {Path(poses).name} does not match the frames: missing {missing[:3]}"
                             + (f" and {len(missing) - 3} more" if len(missing) > 3 else ""))
        _match_poses(path, Path(poses), files, allow_unposed, warn)
        one_hfov = [f for f, e in zip(files, entries) if not e["own_hfov"]]
        if len(files) > max_frames:  # as for a folder without poses: spread over the sequence
            keep = video_frame_indices(len(files), max_frames)
            files, Rs, hfovs = [files[i] for i in keep], [Rs[i] for i in keep], [hfovs[i] for i in keep]
        static = False
    else:
        if path.is_dir():
            files = sorted(p for p in path.iterdir() if (p.is_file() or p.is_symlink()) and p.suffix.lower() in IMAGE_EXTS)
            others = [p.name for p in path.iterdir() if p.is_file() and p.suffix.lower() not in IMAGE_EXTS]
            if not files:
                what = f"only non-image files ({', '.join(others[:3])}...)" if others else "nothing"
                raise InputError(f"{path}: the folder holds {what}; expected frames ({', '.join(sorted(IMAGE_EXTS))})")
            if others:
                warn(f"warning: ignoring {len(others)} non-image file(s) in {path}: {', '.join(others[:3])}")
        elif path.suffix.lower() in VIDEO_EXTS:
            hf = _need_hfov(hfov_deg)
            frames, names, _ = _read_video(path, work_width, max_frames, warn)
            size = video_info(path).size
            footage = Footage(frames, names, [np.eye(3)] * len(frames), [hf] * len(frames), True, [],
                              [tuple(size)] * len(frames), "static (assumed)")

            fps = video_info(path).fps  # one probe of the file, not one per frame

            def reread(name):
                return video_frame(path, int(name.rsplit("#", 1)[1]), fps, REGISTRATION_WIDTH)

            return _poses_from_footage(footage, reread, warn, register)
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
    frames, names, keep_R, keep_h, sizes, files_read = [], [], [], [], [], []
    for f, R, h in zip(files, Rs, hfovs):
        try:
            img, size = read_image(f, work_width)
            check_frame_side(f.name, size, img.shape)
        except InputError as exc:
            skipped.append((f.name, str(exc)))
            if len(files) > 1:  # one image's reason is the error itself
                warn(f"warning: skipping frame {exc}")
            continue
        frames.append(img)
        names.append(str(f.relative_to(Path(poses).parent)) if poses else f.name)
        keep_R.append(R)
        keep_h.append(h)
        sizes.append(size)
        files_read.append(f)
    if not frames:
        if len(files) == 1 and skipped:  # one image: its own reason
            raise InputError(skipped[0][1])
        raise InputError(f"{path}: no frame could be read ({len(skipped)} tried; the first: {skipped[0][1]})"
                         if skipped else f"{path}: no frame could be read")
    shared = set(one_hfov) if poses else set(files_read)  # without poses, every frame takes the one --hfov
    _check_one_size(names, sizes, [f in shared for f in files_read], poses, hfov_deg)
    footage = Footage(frames, names, keep_R, keep_h, static, skipped, sizes,
                      "given" if poses else "static (assumed)")
    if poses:
        return footage
    by_name = {f.name: f for f in files}
    return _poses_from_footage(footage, lambda name: read_image(by_name[name], REGISTRATION_WIDTH)[0], warn,
                               register)


def _poses_from_footage(footage: Footage, reread, warn, register: bool) -> Footage:
    """Without poses: whether the camera moved and, if it did, its rotations from the frames themselves
    (:mod:`estimator.registration`; ``reread(name)`` gives a frame at the registration width). The world
    stays the first frame's camera frame."""
    static_note = ("warning: no --poses given: the camera is taken as static and the world frame is the first "
                   "frame's camera frame")
    if len(footage.frames) < 2 or not register:
        warn(static_note)
        return footage
    from .registration import Featureless, register_frames

    big = [reread(n) for n in footage.names]
    try:
        reg = register_frames(big, footage.hfovs, footage.names)
    except Featureless as exc:
        warn(f"{static_note}: {exc}, so any camera motion goes unseen; pass --poses for a moving camera")
        return footage
    footage.registration = reg.as_json()
    if not reg.moved:
        warn(static_note + " (no camera motion found between its frames)")
        return footage
    steps = [p["rotation_deg"] for p in reg.pairs]
    warn(f"warning: no --poses given: the camera moved ({sum(steps):.1f} deg of rotation over {len(steps)} steps); "
         f"its rotations are estimated from the frames and the world frame is the first frame's camera frame")
    # the vertical: the average camera taken as level, tilted where the sky would otherwise fall below the horizon
    from .core.geometry import cameras_up
    from .core.horizon import leveling_rotation, refine_vertical, sky_directions

    up, vertical = refine_vertical(sky_directions(footage.frames, reg.poses, footage.hfovs), cameras_up(reg.poses))
    footage.registration["vertical"] = vertical
    L = leveling_rotation(up)
    footage.poses = [L @ R for R in reg.poses]
    footage.static, footage.pose_source, footage.R_level_from_world = False, "estimated from the footage", L
    return footage


def _check_one_size(names, sizes, shared, poses, hfov_deg) -> None:
    """Frames that share one horizontal field of view must be one size: a frame of another size under the same
    hfov is another camera (or a crop), and its rays would be wrong. A frame with its own ``hfov_deg`` may differ."""
    seen: dict = {}
    for name, size, sh in zip(names, sizes, shared):
        if sh:
            seen.setdefault(tuple(size), name)
    if len(seen) > 1:
        (s0, n0), (s1, n1) = list(seen.items())[:2]
        where = f"--hfov {hfov_deg:g}" if hfov_deg is not None else f"the top-level hfov_deg of {Path(poses).name}"
        if not poses:
            raise InputError(f"--hfov: frames of different sizes cannot share one field of view ({n0} is "
                             f"{s0[0]}x{s0[1]}, {n1} is {s1[0]}x{s1[1]}); give frames of one camera, or a poses.json "
                             f"with each frame's own hfov_deg")
        raise InputError(f"--poses: frames of different sizes share {where}: {n0} is {s0[0]}x{s0[1]}, {n1} is "
                         f"{s1[0]}x{s1[1]}; give each frame its own hfov_deg in {Path(poses).name}"
                         + (" (without --hfov)" if hfov_deg is not None else ""))


def _need_hfov(hfov_deg) -> float:
    if hfov_deg is None:
        raise InputError("missing hfov_deg: pass --hfov DEG (or give a poses.json with hfov_deg)")
    return _valid_hfov(hfov_deg, "--hfov")


def _valid_hfov(v, where) -> float:
    if isinstance(v, bool):  # JSON true is not 1 degree
        raise InputError(f"{where}: hfov_deg {json.dumps(v)} is not a number")
    try:
        v = float(v)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}: hfov_deg {v!r} is not a number") from exc
    if not 1.0 < v < 179.0:
        raise InputError(f"{where}: hfov_deg {v} is outside (1, 179) degrees")
    return v


def _read_poses(path: Path, hfov_override: float | None):
    if path.is_dir():
        hint = f"; give the file, e.g. {path / 'poses.json'}" if (path / "poses.json").is_file() else ""
        raise InputError(f"--poses: {path} is a folder, not a poses file{hint}")
    if not path.is_file():
        raise InputError(f"--poses: {path} does not exist")
    try:
        data = json.loads(path.read_text(encoding="utf-8-sig"))  # a byte-order mark, as some editors write, too
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"--poses: {path} is not valid JSON ({exc})") from exc
    if not isinstance(data, dict) or not isinstance(data.get("frames"), list) or not data["frames"]:
        raise InputError(f"--poses: {path} needs a non-empty 'frames' list")
    top = data.get("hfov_deg")
    if top is not None and hfov_override is None:
        top = _valid_hfov(top, f"--poses: {path.name} hfov_deg")
    entries, hfovs = [], []
    first: dict[str, int] = {}  # each frame's file (links resolved) -> the entry that names it first
    for i, fr in enumerate(data["frames"]):
        where = f"--poses: {path.name} frame {i}"
        if not isinstance(fr, dict) or "image" not in fr or "R_world_from_camera" not in fr:
            raise InputError(f"{where}: needs 'image' and 'R_world_from_camera'")
        if not isinstance(fr["image"], str) or not fr["image"]:
            raise InputError(f"{where}: 'image' must be a file name relative to {path.name}, got {fr['image']!r}")
        key = os.path.realpath(path.parent / fr["image"])
        if key in first:
            raise InputError(f"{where}: {fr['image']} is listed twice (frames {first[key]} and {i}); each frame "
                             f"must appear once")
        first[key] = i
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
        entries.append({"image": fr["image"], "R": R, "own_hfov": hfov_override is None and "hfov_deg" in fr})
    return entries, hfovs, path.parent


def footage_inputs(path, poses=None) -> list[tuple[Path, str]]:
    """What ``sunlit estimate`` reads, as ``(path, what)`` pairs for :func:`estimator.outputs.check_distinct`:
    PATH, its frames (the images under a folder) and the poses file with the frames it names. Cheap: it lists,
    it reads no image."""
    path = Path(path)
    out = [(path, "PATH")]
    if path.is_dir():
        listing = path.rglob("*") if poses else path.iterdir()
        out += [(p, "PATH frame") for p in listing if p.suffix.lower() in IMAGE_EXTS]
    if poses:
        poses = Path(poses)
        out.append((poses, "--poses"))
        try:
            frames = json.loads(poses.read_text()).get("frames") or []
            out += [(poses.parent / fr["image"], "--poses frame") for fr in frames
                    if isinstance(fr, dict) and isinstance(fr.get("image"), str)]
        except (OSError, UnicodeDecodeError, ValueError, AttributeError):
            pass  # the poses file's own check says what is wrong with it
    return out


def eprint(msg: str) -> None:
    """A warning on stderr, as one line (:func:`estimator.core.errors.one_line`)."""
    print(one_line(msg), file=sys.stderr)
