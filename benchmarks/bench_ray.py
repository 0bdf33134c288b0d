"""Rendering throughput on Ray against the plain path, on this machine: samples per second with the plain
``--workers 1`` and ``--workers 2`` paths and with 1 and 2 Ray workers (a local Ray instance limited to that
many CPUs, one shard per sample so every shard pays its scheduling), and the scheduling overhead per shard
(shard wall time minus the time spent rendering its samples, Blender start-up counted separately).

    python benchmarks/bench_ray.py [--count N] [--preset panorama] [--samples 16]
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp())
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from dataclasses import replace  # noqa: E402

from datagen.config import load_config  # noqa: E402
from datagen.render import render_dataset  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--count", type=int, default=8)
    ap.add_argument("--preset", default="primitive")
    ap.add_argument("--size", type=int, default=128, help="image width and height (default 128)")
    ap.add_argument("--samples", type=int, default=16, help="Cycles samples (default 16)")
    args = ap.parse_args()
    cfg = load_config(None, args.preset)
    cfg = replace(cfg, image=replace(cfg.image, width=args.size, height=args.size, samples=args.samples))
    if cfg.output.kind == "panorama":
        cfg = replace(cfg, output=replace(cfg.output, panorama_width=2 * args.size))
    print(f"{args.count} {args.preset} samples at {args.size} px, {args.samples} spp")
    rates = {}
    with tempfile.TemporaryDirectory() as tmp:
        for w in (1, 2):
            t = time.perf_counter()
            rep = render_dataset(cfg, Path(tmp) / f"plain{w}", args.count, seed=1, workers=w, progress=False,
                                 threads=max(1, (os.cpu_count() or 1) // w))
            rates[f"plain --workers {w}"] = len(rep.rendered) / (time.perf_counter() - t)
        import ray

        from datagen.ray_render import render_dataset_ray
        from estimator.raytools import init_ray

        for w in (1, 2):
            init_ray(None, num_cpus=w)
            t = time.perf_counter()
            rep = render_dataset_ray(cfg, Path(tmp) / f"ray{w}", args.count, seed=1, shards=args.count,
                                     cpus_per_task=1, progress=False)
            wall = time.perf_counter() - t
            rates[f"Ray, {w} worker{'s' if w > 1 else ''}"] = len(rep.rendered) / wall
            sh = rep.ray["shards"]
            render_s = {r["index"]: r["wall_s"] for r in rep.rendered}
            own = [s_["wall_s"] - s_["startup_s"] - render_s[s_["shard"]] for s_ in sh]  # shard k = sample k
            print(f"Ray {w} worker(s): {len(sh)} shards; per shard: Blender start-up "
                  f"{sum(s_['startup_s'] for s_ in sh) / len(sh):.2f} s (first per worker process, 0 after), "
                  f"scheduling and bookkeeping {1000 * sum(own) / len(own):.0f} ms; job wall {wall:.1f} s")
            ray.shutdown()
    base = rates["plain --workers 1"]
    for k, v in rates.items():
        print(f"  {k:22s} {v:6.3f} samples/s  ({v / base:.2f}x plain --workers 1)")


if __name__ == "__main__":
    main()
