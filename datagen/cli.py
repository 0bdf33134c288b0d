"""``sunlit render``: synthetic datasets (triplets, sequences, panoramas) rendered headless with Blender."""

from __future__ import annotations

import sys
from pathlib import Path

from estimator.bounds import int_arg, seed_arg
from estimator.core.errors import InputError

from .preset_list import preset_names


def register(sub, groups: dict) -> None:
    p = sub.add_parser(
        "render", help="render a synthetic dataset with Blender (triplets, sequences, panoramas)",
        description="Render a dataset headless with Blender's Cycles. Give a YAML configuration (read over the "
                    "built-in defaults) or a --preset. Sample i is drawn from (seed, i) alone, so shards and "
                    "workers never change the data. `sunlit render --check DIR` verifies a dataset.",
    )
    p.add_argument("config", nargs="?", help="YAML configuration file (keys as in dataset.yaml's config)")
    p.add_argument("--preset", choices=preset_names(), help="built-in configuration")
    p.add_argument("--out", help="dataset folder to create or resume")
    p.add_argument("--count", type=int_arg(1), default=10, help="number of samples in the dataset (default 10)")
    p.add_argument("--seed", type=seed_arg(), default=0, help="dataset seed (default 0)")
    p.add_argument("--shard", metavar="K/N", help="render only samples i with i %% N == K")
    p.add_argument("--resume", action="store_true", help="continue a killed run; completed samples are kept")
    p.add_argument("--workers", type=int_arg(1), default=1, help="Blender processes in parallel (default 1)")
    p.add_argument("--device", default="cpu", choices=["cpu", "gpu", "optix", "cuda", "hip", "oneapi", "metal"],
                   help="where Cycles renders: cpu (default), gpu (the first of OptiX, CUDA, HIP, oneAPI, Metal "
                        "with a device) or one backend by name; without that device it warns and renders on the "
                        "CPU. The same seed gives the same scene, sun and labels on any device (pixels differ "
                        "within noise); the device used goes into each sample's timings.json")
    p.add_argument("--check", metavar="DIR", help="verify an existing dataset instead of rendering")
    p.add_argument("--develop", metavar="DIR", help="develop the linear renders of an existing dataset again "
                                                   "through CONFIG's camera pipeline (only 'pipeline' may differ; "
                                                   "no Blender, seconds per thousand views)")
    r = p.add_argument_group("Ray (the sunlit[ray] extra): render across a cluster")
    r.add_argument("--ray", nargs="?", const="local", metavar="ADDRESS",
                   help="render as Ray tasks, one warm Blender per shard; without ADDRESS a local Ray instance "
                        "is started, with one (e.g. HEAD:6379 or auto) the cluster is joined")
    r.add_argument("--ray-shards", type=int_arg(1), metavar="N", help="shards of samples (default: 2 per cluster CPU)")
    r.add_argument("--ray-storage", choices=["shared", "local"], default="shared",
                   help="shared: nodes write into --out on a shared file system (default); local: nodes render "
                        "into --ray-local-dir and each sample is gathered into --out on this machine")
    r.add_argument("--ray-local-dir", metavar="DIR", help="node-local folder for --ray-storage local "
                                                            "(default: the system temp folder)")
    r.add_argument("--ray-cpus-per-task", type=int_arg(1), default=1, metavar="N",
                   help="CPUs (and Cycles threads) per shard task (default 1)")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.check:
        from .check import check_dataset
        from .render import parse_shard

        report = check_dataset(Path(args.check), parse_shard(args.shard))
        print(report.text())
        return 0 if report.ok else 1
    if bool(args.config) == bool(args.preset):
        raise InputError("give either a CONFIG.yaml or --preset NAME")
    if not args.out and not args.develop:
        raise InputError("--out: the dataset folder is required")
    from estimator.outputs import check_output_dir

    from .config import load_config
    from .render import parse_shard, render_dataset

    out = check_output_dir(args.develop or args.out, "--develop" if args.develop else "--out")
    if args.config:  # the recipe is an input: the dataset's own files must not replace it
        from estimator.outputs import check_distinct

        check_distinct([(out / "dataset.yaml", "--develop" if args.develop else "--out")], [(args.config, "CONFIG")])

    cfg = load_config(args.config, args.preset)
    if not args.develop:
        from ._bpy import require_render_extra

        require_render_extra()
    if args.develop:
        from .develop import develop_dataset

        print(f"developed {develop_dataset(cfg, args.develop)} views of {args.develop}")
        return 0
    if args.ray:
        if args.shard or args.workers != 1:
            raise InputError("--ray: shards and workers come from the Ray cluster; drop --shard and --workers")
        if args.device != "cpu":
            raise InputError("--device: Ray tasks render on their nodes' CPUs; drop --device or --ray")
        from .ray_render import render_dataset_ray

        rep = render_dataset_ray(cfg, args.out, args.count, args.seed, args.resume, args.preset, args.ray,
                                 args.ray_shards, args.ray_storage, args.ray_local_dir, args.ray_cpus_per_task,
                                 recipe=args.config)
    else:
        rep = render_dataset(cfg, args.out, args.count, args.seed, parse_shard(args.shard), args.resume,
                             args.workers, preset=args.preset, device=args.device, recipe=args.config)
    n = len(rep.rendered)
    if n:
        cyc = sum(r["cycles_total_s"] for r in rep.rendered)
        wall = sum(r["wall_s"] for r in rep.rendered)
        print(f"rendered {n} samples in {rep.wall_s:.1f} s ({rep.wall_s / n:.2f} s/sample, "
              f"overhead ratio wall/Cycles {wall / max(cyc, 1e-9):.2f}); skipped {rep.skipped} already done")
    else:
        print(f"nothing to render; {rep.skipped} samples already done")
    if rep.ray:
        sh = rep.ray["shards"]
        again = sum(v - 1 for v in rep.ray["deliveries"].values() if v > 1)
        print(f"Ray: {rep.ray['n_shards']} shards, {len(rep.ray['task_starts'])} task starts "
              f"({len(rep.ray['task_starts']) - rep.ray['n_shards']} retried), {again} duplicate deliveries dropped, "
              f"Blender start-up {sum(s['startup_s'] for s in sh) / max(len(sh), 1):.2f} s per shard, "
              f"storage {rep.ray['storage']}")
    if rep.failed:
        print(f"{len(rep.failed)} samples failed", file=sys.stderr)
        return 1
    return 0
