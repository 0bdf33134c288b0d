"""datagen speed and memory on this machine: seconds per triplet at 288x288 (primitive, realistic, default
sampling), overhead ratio (wall / Cycles' own total time), peak memory growth over many samples in one warm
process, sequence frames per second and panoramas per minute.

    python benchmarks/bench_datagen.py [--triplets N] [--memory-samples N]
"""

import argparse
import os
import resource
import sys
import tempfile
import time

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp())
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from datagen.config import (
    RenderConfig,  # noqa: E402
    load_config,  # noqa: E402
)
from datagen.render import Renderer  # noqa: E402
from estimator import config as cfgmod  # noqa: E402


def rss_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    return float("nan")


def run(cfg, n, tmp, label):
    r = Renderer(cfg)
    r.render_sample(tmp, 0, 10_000)  # warm-up (first scene build, kernel load)
    t0 = time.perf_counter()
    res = [r.render_sample(tmp, 0, i) for i in range(n)]
    wall = time.perf_counter() - t0
    cyc = sum(x["cycles_total_s"] for x in res)
    renders = sum(x["renders"] for x in res)
    print(f"{label:28s} {wall / n:7.2f} s/sample  {renders / wall:6.2f} renders/s  overhead wall/Cycles "
          f"{wall / cyc:5.2f}")
    return wall / n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--triplets", type=int, default=3)
    ap.add_argument("--memory-samples", type=int, default=60)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        from pathlib import Path

        tmp = Path(tmp)
        for preset in ("primitive", "realistic"):
            run(load_config(preset=preset), a.triplets, tmp / preset, f"triplet {preset} 288/64spp")
        seq = load_config(preset="sequence")
        s = run(seq, 1, tmp / "seq", "sequence 8x320x240/16spp")
        print(f"{'':28s} {seq.output.frames / s:7.2f} sequence frames/s")
        pano = cfgmod.from_dict(RenderConfig, cfgmod.merge(cfgmod.to_dict(load_config(preset="panorama")),
                                                           {"output": {"panorama_width": 512}}))
        p = run(pano, 2, tmp / "pano", "panorama 512x256/16spp")
        print(f"{'':28s} {60 / p:7.2f} panoramas/min")
        small = cfgmod.from_dict(RenderConfig, cfgmod.merge(cfgmod.to_dict(load_config(preset="realistic")),
                                                            {"image": {"width": 64, "height": 64, "samples": 2}}))
        r = Renderer(small)
        base = None
        for i in range(a.memory_samples):
            r.render_sample(tmp / "mem", 1, i)
            if i == 4:
                base = rss_mb()
        end = rss_mb()
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(f"memory over {a.memory_samples} realistic triplets in one process: RSS after 5 {base:.0f} MB, "
              f"after {a.memory_samples} {end:.0f} MB (growth {100 * (end - base) / base:+.1f} %), peak {peak:.0f} MB")


if __name__ == "__main__":
    main()
