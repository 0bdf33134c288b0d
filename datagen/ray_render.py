"""``sunlit render --ray [ADDRESS]``: the same dataset, rendered across a Ray cluster.

The missing samples are dealt into N shards (the k-th missing sample into shard k % N); each shard is one Ray
task that keeps one warm Blender (a :class:`datagen.render.Renderer`, cached per worker process) and renders
its samples in order. Sample i is drawn from (seed, i) alone, so the result is the single-process dataset, sample for sample.

A ``Collector`` actor on the driver's node is the job's one source of truth: tasks ask it before rendering a
sample and report every completed one to it, so a task that Ray retries after its worker died skips what was
already delivered, and no sample is counted twice. Storage:

- ``shared``: every node writes straight into ``--out`` (a shared file system), atomically as without Ray;
- ``local``: a node renders into a folder of its own (``--ray-local-dir``) and sends each completed sample
  to the collector, which writes it into ``--out`` on the driver's node (atomically, by rename).
"""

from __future__ import annotations

import io
import os
import shutil
import tarfile
import tempfile
import time
from pathlib import Path

from estimator import config as _cfg
from estimator.core.errors import InputError
from estimator.dataset import sample_name

from .config import RenderConfig
from .render import RenderReport, prepare_dataset

STORAGE = ("shared", "local")


def _pack(folder: Path) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        tar.add(folder, arcname=folder.name)
    return buf.getvalue()


def _unpack(data: bytes, out_dir: Path, name: str) -> None:
    tmp_root = out_dir / ".tmp"
    tmp_root.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f"{name}.ray.", dir=tmp_root))
    try:
        with tarfile.open(fileobj=io.BytesIO(data), mode="r") as tar:
            tar.extractall(work, filter="data")
        if not (out_dir / name).exists():
            os.rename(work / name, out_dir / name)
    finally:
        shutil.rmtree(work, ignore_errors=True)


class Collector:
    """Ray actor on the driver's node: which samples are done, how often each was delivered, and (local
    storage) writing delivered samples into the dataset folder."""

    def __init__(self, out_dir: str, kind: str):
        self.out_dir, self.kind = Path(out_dir), kind
        self.results: dict[int, dict] = {}
        self.deliveries: dict[int, int] = {}
        self.workers: list[tuple[int, int]] = []  # (shard, pid) per task start, retries included

    def started(self, shard: int, pid: int) -> None:
        self.workers.append((shard, pid))

    def is_done(self, index: int) -> bool:
        if index in self.results:
            return True
        if (self.out_dir / sample_name(self.kind, index)).exists():
            # whole on disk (samples are renamed into place when complete) from a worker that was killed
            # before it reported: count it once, or its retry would skip it and it would never be reported
            self.results[index] = {"index": index, "recovered": True, "wall_s": 0.0, "cycles_render_s": 0.0,
                                   "cycles_total_s": 0.0, "renders": 0}
            self.deliveries[index] = self.deliveries.get(index, 0) + 1
            return True
        return False

    def deliver(self, index: int, result: dict, archive: bytes | None = None) -> bool:
        self.deliveries[index] = self.deliveries.get(index, 0) + 1
        if index in self.results and "error" not in self.results[index]:
            return False
        if archive is not None:
            _unpack(archive, self.out_dir, sample_name(self.kind, index))
        self.results[index] = result
        return True

    def done_count(self) -> int:
        return len(self.results)

    def summary(self) -> dict:
        return {"results": dict(self.results), "deliveries": dict(self.deliveries), "workers": list(self.workers)}


_RENDERER = None  # (config key, Renderer) of this worker process, reused by later shards


def render_shard(cfg_dict: dict, out_dir: str, seed: int, indices: list[int], shard: int, collector,
                 storage: str, local_dir: str, threads: int) -> dict:
    """One Ray task: render ``indices`` in one warm Blender, skipping samples the collector already has."""
    import ray

    from .render import _clean_sys_path

    global _RENDERER
    collector.started.remote(shard, os.getpid())
    t0 = time.perf_counter()
    key = (repr(sorted(cfg_dict.items())), threads)
    if _RENDERER is None or _RENDERER[0] != key:
        _clean_sys_path()
        from .render import Renderer

        _RENDERER = (key, Renderer(_cfg.from_dict(RenderConfig, cfg_dict), threads))
    renderer = _RENDERER[1]
    startup = time.perf_counter() - t0
    kind = renderer.cfg.output.kind
    if storage == "local":
        target = Path(local_dir) / f"sunlit-{Path(out_dir).name}-{seed}"
        target.mkdir(parents=True, exist_ok=True)
    else:
        target = Path(out_dir)
    rendered = skipped = 0
    for i in indices:
        if ray.get(collector.is_done.remote(i)):
            skipped += 1
            continue
        try:
            res = renderer.render_sample(target, seed, i)
        except Exception as exc:  # report, go on with the shard
            ray.get(collector.deliver.remote(i, {"index": i, "error": f"{type(exc).__name__}: {exc}"}))
            continue
        res["shard"], res["pid"] = shard, os.getpid()
        archive = None
        if storage == "local":
            archive = _pack(target / sample_name(kind, i))
        ray.get(collector.deliver.remote(i, res, archive))
        if storage == "local":
            shutil.rmtree(target / sample_name(kind, i), ignore_errors=True)
        rendered += 1
    if storage == "local":
        try:
            target.rmdir()  # only when empty: another shard on this node may still be using it
        except OSError:
            pass
    return {"shard": shard, "rendered": rendered, "skipped": skipped, "startup_s": startup,
            "wall_s": time.perf_counter() - t0, "pid": os.getpid()}


def render_dataset_ray(cfg: RenderConfig, out_dir: str | Path, count: int, seed: int = 0, resume: bool = False,
                       preset: str | None = None, address: str | None = None, shards: int | None = None,
                       storage: str = "shared", local_dir: str | None = None, cpus_per_task: int = 1,
                       progress: bool = True, max_retries: int = 3, recipe: str | None = None) -> RenderReport:
    """Render the missing samples of the dataset in ``out_dir`` as Ray tasks; see the module docstring."""
    from tqdm import tqdm

    from estimator.raytools import cluster_cpus, driver_node_affinity, init_ray, wait_all

    if count < 1:
        raise InputError("--count: must be >= 1")
    if storage not in STORAGE:
        raise InputError(f"--ray-storage: choose from {', '.join(STORAGE)}, got {storage!r}")
    if shards is not None and shards < 1:
        raise InputError("--ray-shards: must be >= 1")
    out_dir = Path(out_dir).resolve()
    prepare_dataset(cfg, out_dir, count, seed, resume, preset, recipe)
    kind = cfg.output.kind
    todo = [i for i in range(count) if not (out_dir / sample_name(kind, i)).exists()]
    skipped = count - len(todo)
    shutil.rmtree(out_dir / ".tmp", ignore_errors=True)  # leftovers of a killed run
    t0 = time.perf_counter()
    if not todo:
        return RenderReport([], skipped, [], 0.0)
    ray = init_ray(address)
    n_shards = max(1, min(len(todo), shards or 2 * cluster_cpus(ray)))
    col = ray.remote(Collector).options(scheduling_strategy=driver_node_affinity(ray), num_cpus=0)
    collector = col.remote(str(out_dir), kind)
    task = ray.remote(render_shard).options(num_cpus=cpus_per_task, max_retries=max_retries,
                                            retry_exceptions=False)
    cfg_dict = _cfg.to_dict(cfg)
    local = local_dir or tempfile.gettempdir()
    refs = [task.remote(cfg_dict, str(out_dir), seed, todo[k::n_shards], k, collector, storage, local, cpus_per_task)
            for k in range(n_shards)]
    bar = tqdm(total=len(todo), unit="sample", desc=f"render {kind} on Ray ({n_shards} shards)",
               disable=not progress, dynamic_ncols=True)
    task_error = None
    try:
        shard_reports = wait_all(ray, refs, bar, poll=lambda: ray.get(collector.done_count.remote()))
    except ray.exceptions.RayError as exc:  # a shard that failed even after its retries
        shard_reports, task_error = [], f"{type(exc).__name__}: {str(exc).splitlines()[0]}"
    finally:
        bar.close()
    summary = ray.get(collector.summary.remote())
    ray.kill(collector)
    shutil.rmtree(out_dir / ".tmp", ignore_errors=True)
    for i in todo:
        if i not in summary["results"]:
            summary["results"][i] = {"index": i, "error": task_error or "not rendered"}
    results = [summary["results"][i] for i in sorted(summary["results"])]
    return RenderReport([r for r in results if "error" not in r], skipped, [r for r in results if "error" in r],
                        time.perf_counter() - t0,
                        ray={"shards": shard_reports, "deliveries": summary["deliveries"], "n_shards": n_shards,
                             "task_starts": summary["workers"], "storage": storage})
