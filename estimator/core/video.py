"""Reading single frames of a video by seeking (imageio-ffmpeg's bundled ffmpeg), so that a long clip costs
what its sampled frames cost. Used by ``sunlit estimate`` on .mp4/.mov files and by the Blender add-on on
movie clips, which therefore see the same pixels."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .crops import resize_to_width
from .errors import InputError


@dataclass(frozen=True)
class VideoInfo:
    fps: float
    duration_s: float
    frames: int  # fps x duration, rounded: what the container reports
    size: tuple[int, int]  # (width, height) as displayed (rotation applied)


def ffmpeg_message(exc: Exception) -> str:
    """The informative line of an ffmpeg error (no banner, no configuration dump)."""
    import re

    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    keep = [ln for ln in lines if not ln.startswith(("ffmpeg version", "built with", "configuration:", "lib"))]
    reading = [ln for ln in keep if ln.startswith("[in#")]  # what went wrong reading the file, not the pipe's
    if reading:  # echo of it ("Error opening output files: Invalid argument")
        return re.sub(r"^\[in#[^\]]*\]\s*", "", reading[-1])[:200]
    inside = [ln for ln in keep if not ln.startswith(("Error opening output", "[out#", "Output #", "Conversion failed"))]
    return (inside or keep or lines or [type(exc).__name__])[-1][:200]


def video_info(path: str | Path) -> VideoInfo:
    import imageio_ffmpeg

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: the video file does not exist")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: the file is empty (0 bytes); it is not a video")
    try:
        gen = imageio_ffmpeg.read_frames(str(path))
        meta = next(gen)
        gen.close()
    except Exception as exc:  # imageio-ffmpeg raises a variety of errors for broken files
        streams = video_streams(path)
        if streams and "Video" not in streams:
            held = f" (it holds {', '.join(sorted(set(streams)))} only)"
            raise InputError(f"{path}: the file has no video stream{held}; give a video, a folder of frames or an "
                             f"image") from exc
        raise InputError(f"{path}: cannot read video ({ffmpeg_message(exc)})") from exc
    fps, dur = float(meta.get("fps") or 0), float(meta.get("duration") or 0)
    n = int(round(fps * dur)) if fps > 0 and dur > 0 else 0
    if n < 1:
        raise InputError(f"{path}: the video reports no frames (duration {dur:g} s at {fps:g} fps)")
    return VideoInfo(fps, dur, n, tuple(int(x) for x in meta.get("size", (0, 0))))


def video_streams(path: str | Path) -> list[str] | None:
    """The kinds of the streams in a media file (``Video``, ``Audio``, ``Subtitle``, ``Data``) as ffmpeg lists
    them; None when ffmpeg cannot be asked."""
    import re
    import subprocess

    import imageio_ffmpeg

    try:
        r = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)], check=False,
                           capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return re.findall(r"^\s*Stream #\S+.*?: (Video|Audio|Subtitle|Data|Attachment):", r.stderr, re.MULTILINE)


def frame_at_time(path: str | Path, t: float, scale_width: int) -> np.ndarray | None:
    """The first frame at or after time ``t`` (seconds) as uint8 RGB: ffmpeg seeks to the key frame before it
    and decodes from there, scaled to at most ``scale_width`` on the way out. None past the end."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path), input_params=["-ss", f"{max(t, 0.0):.4f}"],
                                     output_params=["-frames:v", "1", "-vf", f"scale='min({scale_width},iw)':-2"])
    try:
        meta = next(gen)
        w, h = meta["size"]
        buf = next(gen, None)
    finally:
        gen.close()
    if buf is None:
        return None
    return np.frombuffer(buf, np.uint8)[: w * h * 3].reshape(h, w, 3)


def video_frame(path: str | Path, index: int, fps: float, work_width: int) -> np.ndarray | None:
    """Frame ``index`` (0-based) as uint8 RGB downscaled to ``work_width``; None past the real end. ffmpeg is
    asked for a quarter frame early, since it keeps the frames from the requested time on."""
    fr = frame_at_time(path, (index - 0.25) / fps, 2 * work_width)
    return None if fr is None else resize_to_width(fr, work_width)


def parse_ffmpeg_metadata(text: str) -> dict:
    """``creation_time`` (ISO 8601 with offset) and ``latitude``/``longitude`` (degrees, from an ISO 6709
    ``location`` tag such as phones write, e.g. ``+48.8584+002.2945/``) from ffmpeg's description of a file;
    keys are missing where the file has none."""
    import re

    out: dict = {}
    m = re.search(r"^\s*creation_time\s*:\s*(\S+)", text, re.M)
    if m:
        out["creation_time"] = m.group(1).replace("Z", "+00:00")
    m = re.search(r"^\s*location(?:-eng)?\s*:\s*([+-]\d+(?:\.\d+)?)([+-]\d+(?:\.\d+)?)", text, re.M)
    if m:
        lat, lon = float(m.group(1)), float(m.group(2))
        if -90 <= lat <= 90 and -180 <= lon <= 180:
            out["latitude"], out["longitude"] = lat, lon
    return out


def video_metadata(path: str | Path) -> dict:
    """Place and time recorded in a video file (see :func:`parse_ffmpeg_metadata`), read by the bundled
    ffmpeg; {} where there are none or the file cannot be read."""
    import subprocess

    import imageio_ffmpeg

    try:
        r = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)], capture_output=True,
                           text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return {}
    return parse_ffmpeg_metadata(r.stderr)
