"""Reading long videos: time and peak memory of `sunlit estimate`'s footage reader on generated 1080p clips,
seeking to the sampled frames (now) against decoding every frame (before), each in a fresh process.

    .venv/bin/python benchmarks/bench_footage.py [--minutes 10] [--frames 64]

The clips are ffmpeg's test pattern at 24 fps, H.264 (ultrafast, a key frame every 2 s), made once under
build/bench-footage/."""

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from common import timeit  # noqa: F401  (puts the repository on sys.path)

ROOT = Path(__file__).resolve().parents[1]
CACHE = ROOT / "build" / "bench-footage"

CHILD = r"""
import json, resource, sys, time
import numpy as np
from pathlib import Path
mode, path, frames = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
t = time.perf_counter()
if mode == "seek":
    from estimator.footage import load_footage
    fo = load_footage(path, hfov_deg=60, max_frames=frames, warn=lambda m: None)
    n = len(fo.frames)
else:  # the reader before: decode every frame, keep the sampled ones
    import imageio.v3 as iio
    from estimator.core.crops import WORK_WIDTH, resize_to_width
    kept = [resize_to_width(np.asarray(f)[..., :3], WORK_WIDTH) for f in iio.imiter(path, plugin="FFMPEG")]
    n = min(frames, len(kept))
print(json.dumps({"s": time.perf_counter() - t, "frames": n,
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def clip(minutes: float) -> Path:
    import imageio_ffmpeg

    CACHE.mkdir(parents=True, exist_ok=True)
    p = CACHE / f"testsrc-1080p-{minutes:g}min.mp4"
    if not p.is_file():
        print(f"  making {p.name} ...", flush=True)
        subprocess.run(
            [
                imageio_ffmpeg.get_ffmpeg_exe(),
                "-v",
                "error",
                "-y",
                "-f",
                "lavfi",
                "-i",
                "testsrc2=size=1920x1080:rate=24",
                "-t",
                str(60 * minutes),
                "-c:v",
                "libx264",
                "-preset",
                "ultrafast",
                "-g",
                "48",
                "-pix_fmt",
                "yuv420p",
                str(p),
            ],
            check=True,
        )
    return p


def measure(mode: str, path: Path, frames: int) -> dict:
    r = subprocess.run(
        [sys.executable, "-c", CHILD, mode, str(path), str(frames)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=True,
    )
    return json.loads(r.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--frames", type=int, default=64)
    ap.add_argument(
        "--before-minutes",
        type=float,
        default=1.0,
        help="length of the clip on which the old whole-decode reader is timed (it takes minutes)",
    )
    a = ap.parse_args()
    print(f"1080p H.264 clips, {a.frames} sampled frames, this machine:")
    short = clip(a.before_minutes)
    for mode in ("decode-all", "seek"):
        m = measure(mode, short, a.frames)
        print(
            f"  {a.before_minutes:g}-min clip, {mode:<10}: {m['s']:7.1f} s, peak {m['peak_mb']:6.0f} MB "
            f"({m['frames']} frames)"
        )
    long = clip(a.minutes)
    t = time.perf_counter()
    m = measure("seek", long, a.frames)
    print(
        f"  {a.minutes:g}-min clip, seek      : {m['s']:7.1f} s, peak {m['peak_mb']:6.0f} MB "
        f"({m['frames']} frames; "
        f"{time.perf_counter() - t:.1f} s with the process start)"
    )


if __name__ == "__main__":
    main()
