"""``sunlit render``: synthetic datasets (triplets, sequences, panoramas) rendered headless with Blender."""

from __future__ import annotations

import sys
from pathlib import Path

from estimator.errors import InputError

from .config import preset_names


def register(sub) -> None:
    p = sub.add_parser(
        "render", help="render a synthetic dataset with Blender (triplets, sequences, panoramas)",
        description="Render a dataset headless with Blender's Cycles. Give a YAML configuration (read over the "
                    "built-in defaults) or a --preset. Sample i is drawn from (seed, i) alone, so shards and "
                    "workers never change the data. `sunlit render --check DIR` verifies a dataset.",
    )
    p.add_argument("config", nargs="?", help="YAML configuration file (keys as in dataset.yaml's config)")
    p.add_argument("--preset", choices=preset_names(), help="built-in configuration")
    p.add_argument("--out", help="dataset folder to create or resume")
    p.add_argument("--count", type=int, default=10, help="number of samples in the dataset (default 10)")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument("--shard", metavar="K/N", help="render only samples i with i %% N == K")
    p.add_argument("--resume", action="store_true", help="continue a killed run; completed samples are kept")
    p.add_argument("--workers", type=int, default=1, help="Blender processes in parallel (default 1)")
    p.add_argument("--check", metavar="DIR", help="verify an existing dataset instead of rendering")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.check:
        from .check import check_dataset

        report = check_dataset(Path(args.check))
        print(report.text())
        return 0 if report.ok else 1
    if bool(args.config) == bool(args.preset):
        raise InputError("give either a CONFIG.yaml or --preset NAME")
    if not args.out:
        raise InputError("--out: the dataset folder is required")
    from .config import load_config
    from .render import parse_shard, render_dataset

    cfg = load_config(args.config, args.preset)
    rep = render_dataset(cfg, args.out, args.count, args.seed, parse_shard(args.shard), args.resume, args.workers,
                         preset=args.preset)
    n = len(rep.rendered)
    if n:
        cyc = sum(r["cycles_total_s"] for r in rep.rendered)
        wall = sum(r["wall_s"] for r in rep.rendered)
        print(f"rendered {n} samples in {rep.wall_s:.1f} s ({rep.wall_s / n:.2f} s/sample, "
              f"overhead ratio wall/Cycles {wall / max(cyc, 1e-9):.2f}); skipped {rep.skipped} already done")
    else:
        print(f"nothing to render; {rep.skipped} samples already done")
    if rep.failed:
        print(f"{len(rep.failed)} samples failed", file=sys.stderr)
        return 1
    return 0
