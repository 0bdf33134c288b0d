"""Scale-out on Ray (the sunlit[ray] extra), on a local Ray instance with 2 CPUs started here: sharded
rendering gives the single-process dataset, a killed worker is retried without duplicates or gaps, and
evaluation on Ray gives the same figures."""

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

ray = pytest.importorskip("ray")

from datagen.config import load_config  # noqa: E402
from datagen.render import render_dataset  # noqa: E402
from estimator.exr import read_exr  # noqa: E402

pytestmark = pytest.mark.slow  # Blender, training or the add-on: left out of `make test-fast`

TINY = "scene: {kind: primitive, objects: [3, 5]}\nimage: {width: 48, height: 48, samples: 2}\n"


@pytest.fixture(scope="module")
def local_ray():
    from estimator.raytools import init_ray

    r = init_ray(None, num_cpus=2)
    yield r
    r.shutdown()


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    p = tmp_path_factory.mktemp("raycfg") / "cfg.yaml"
    p.write_text(TINY)
    return load_config(p)


@pytest.fixture(scope="module")
def reference(cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("rayref") / "ds"
    rep = render_dataset(cfg, out, count=4, seed=5, progress=False)
    assert not rep.failed
    return out


def _files(root):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


def _same_dataset(a, b):
    assert _files(a) == _files(b)
    for rel in _files(a):
        if rel.endswith("meta.json"):
            x, y = json.loads((a / rel).read_text()), json.loads((b / rel).read_text())
            x.pop("render"), y.pop("render")
            assert x == y, rel
        elif rel.endswith(".exr") and ("albedo" in rel or "normal" in rel):
            assert np.array_equal(read_exr(a / rel), read_exr(b / rel)), rel


@pytest.mark.parametrize("storage", ["shared", "local"])
def test_three_shards_give_the_single_process_dataset(local_ray, cfg, reference, tmp_path, storage):
    from datagen.ray_render import render_dataset_ray

    out = tmp_path / "ds"
    rep = render_dataset_ray(cfg, out, count=4, seed=5, shards=3, storage=storage, local_dir=str(tmp_path / "node"),
                             progress=False)
    assert not rep.failed and sorted(r["index"] for r in rep.rendered) == [0, 1, 2, 3]
    assert rep.ray["n_shards"] == 3 and sorted({r["shard"] for r in rep.rendered}) == [0, 1, 2]
    assert all(v == 1 for v in rep.ray["deliveries"].values())
    _same_dataset(reference, out)
    assert not (out / ".tmp").exists()
    # nothing left to do: a resumed run renders nothing
    again = render_dataset_ray(cfg, out, count=4, seed=5, resume=True, progress=False)
    assert again.rendered == [] and again.skipped == 4


def test_a_killed_worker_is_retried_without_duplicates_or_gaps(local_ray, cfg, reference, tmp_path):
    import psutil

    from datagen.ray_render import render_dataset_ray

    out = tmp_path / "ds"
    box = {}
    th = threading.Thread(target=lambda: box.update(rep=render_dataset_ray(cfg, out, count=4, seed=5, shards=2,
                                                                           progress=False)))
    th.start()
    killed = None
    deadline = time.time() + 240
    while time.time() < deadline and killed is None and th.is_alive():
        if any(out.glob("triplet_*")):  # one sample is done: kill a worker that is still rendering
            for p in psutil.process_iter(["pid", "cmdline"]):
                if any("ray::render_shard" in c for c in (p.info["cmdline"] or [])):
                    os.kill(p.info["pid"], signal.SIGKILL)
                    killed = p.info["pid"]
                    break
        time.sleep(0.2)
    th.join(300)
    assert killed is not None, "no rendering worker was found to kill"
    rep = box["rep"]
    assert not rep.failed
    assert len(rep.ray["task_starts"]) == 3  # two shards, one of them started again
    assert killed in [pid for _, pid in rep.ray["task_starts"]]
    assert sorted(r["index"] for r in rep.rendered) == [0, 1, 2, 3]
    assert all(v == 1 for v in rep.ray["deliveries"].values())  # nothing rendered and delivered twice
    _same_dataset(reference, out)


def test_eval_on_ray_gives_the_same_report(local_ray, tmp_path):
    from synthetic import sequence

    from estimator.evaluate import evaluate_sequences

    data = tmp_path / "seqs"
    data.mkdir()
    for i, (el, az) in enumerate(((30, 200), (50, 80), (20, 300))):
        folder, sun = sequence(data / f"seq_{i:06d}", frames=3, el=el, az=az)
        poses = json.loads((folder / "poses.json").read_text())
        poses["sun_world"] = sun.tolist()
        (folder / "poses.json").write_text(json.dumps(poses))
    here = evaluate_sequences([data], out_dir=tmp_path / "a", crops=8, progress=False)
    there = evaluate_sequences([data], out_dir=tmp_path / "b", crops=8, progress=False, ray_address="local")
    assert [s["sequence"] for s in here["sequences"]] == [s["sequence"] for s in there["sequences"]]
    assert np.allclose([s["error_deg"] for s in here["sequences"]], [s["error_deg"] for s in there["sequences"]])
    assert here["stats"] == there["stats"]


def test_without_ray_the_error_says_how_to_install(monkeypatch):
    import sys

    from estimator.core.errors import InputError
    from estimator.raytools import ray_module

    monkeypatch.setitem(sys.modules, "ray", None)
    with pytest.raises(InputError, match=r"sunlit\[ray\]"):
        ray_module()
