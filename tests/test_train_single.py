"""``sunlit train single`` on panoramas of the project's own sky model (tiny preset)."""

import csv
import subprocess
import sys

import numpy as np
import pytest
import torch
import yaml
from synthetic import pano_dataset

from estimator.train_single import load_train_config, train

pytestmark = pytest.mark.slow  # Blender, training or the add-on: left out of `make test-fast`


@pytest.fixture(scope="module")
def panos(tmp_path_factory):
    return pano_dataset(tmp_path_factory.mktemp("panos") / "ds", 12)


def _weights(path):
    return torch.load(path, map_location="cpu", weights_only=False)["model"]


def test_train_reduces_loss_exports_and_resumes_exactly(panos, tmp_path):
    cfg = load_train_config(preset="tiny")
    from dataclasses import replace

    cfg = replace(cfg, epochs=3, steps_per_epoch=6, lr=3e-3)
    straight = tmp_path / "straight"
    card = train(cfg, [panos], straight, progress=False, log=lambda m: None)
    rows = list(csv.DictReader(open(straight / "log.csv")))
    assert len(rows) == 3
    assert float(rows[-1]["loss"]) < float(rows[0]["loss"])
    for f in ("config.yaml", "last.pt", "best.pt", "model.onnx", "model.json"):
        assert (straight / f).is_file()
    assert yaml.safe_load((straight / "config.yaml").read_text())["train_single"]["epochs"] == 3
    assert card["input_size"] == 32 and card["epochs"] == 3
    # a run stopped by its time budget after one epoch, then resumed, ends with the same weights
    killed = tmp_path / "killed"
    train(replace(cfg, max_minutes=1e-9), [panos], killed, progress=False, log=lambda m: None)
    assert len(list(csv.DictReader(open(killed / "log.csv")))) == 1
    train(cfg, [panos], killed, resume=True, progress=False, log=lambda m: None)
    a, b = _weights(straight / "last.pt"), _weights(killed / "last.pt")
    assert all(torch.allclose(a[k].float(), b[k].float(), atol=1e-5) for k in a)


def test_checkpoint_reloads_to_identical_outputs(panos, tmp_path):
    from dataclasses import replace

    from estimator.checkpoints import TorchSunNet
    from estimator.models import build_sunnet

    cfg = replace(load_train_config(preset="tiny"), epochs=1, steps_per_epoch=2)
    train(cfg, [panos], tmp_path / "r", progress=False, log=lambda m: None)
    ck = torch.load(tmp_path / "r/best.pt", map_location="cpu", weights_only=False)
    m = build_sunnet("tiny")
    m.load_state_dict(ck["model"])
    m.eval()
    x = np.random.default_rng(0).random((3, 3, 32, 32), dtype=np.float32)
    with torch.no_grad():
        ref = m(torch.from_numpy(x)).numpy()
    assert np.array_equal(TorchSunNet(tmp_path / "r/best.pt").predict(x), ref.astype(np.float64))


def test_train_cli_refuses_existing_run_and_bad_data(panos, tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "x").write_text("")
    base = [sys.executable, "-m", "estimator.cli", "train", "single", "--preset", "tiny"]
    r = subprocess.run(base + ["--data", str(panos), "--out", str(tmp_path / "run")], capture_output=True, text=True)
    assert r.returncode == 2 and "--resume" in r.stderr
    r = subprocess.run(base + ["--data", str(tmp_path), "--out", str(tmp_path / "r2")], capture_output=True, text=True)
    assert r.returncode == 2 and "dataset.yaml" in r.stderr
    cfg = tmp_path / "c.yaml"
    cfg.write_text("learning_rate: 0.1\n")
    r = subprocess.run(base + [str(cfg), "--data", str(panos), "--out", str(tmp_path / "r3")], capture_output=True, text=True)
    assert r.returncode == 2 and "learning_rate" in r.stderr
    cfg.write_text("sun_loss: l2\n")
    r = subprocess.run(base + [str(cfg), "--data", str(panos), "--out", str(tmp_path / "r4")], capture_output=True, text=True)
    assert r.returncode == 2 and "sun_loss must be one of eq4.4, decoupled" in r.stderr
    assert not (tmp_path / "r4").exists()


def test_decoupled_loss_trains_and_its_card_says_so(panos, tmp_path):
    from dataclasses import replace

    cfg = replace(load_train_config(preset="tiny"), epochs=2, steps_per_epoch=4, lr=3e-3, sun_loss="decoupled")
    # cut after the first epoch and resumed: the best epoch's angle comes back from last.pt with the score
    train(replace(cfg, max_minutes=1e-9), [panos], tmp_path / "r", progress=False, log=lambda m: None)
    card = train(cfg, [panos], tmp_path / "r", resume=True, progress=False, log=lambda m: None)
    rows = list(csv.DictReader(open(tmp_path / "r" / "log.csv")))
    assert card["sun_loss"] == "decoupled" and len(rows) == 2
    best = min(rows, key=lambda r: float(r["val_loss"]))  # early stopping on the loss, the card's angle from that epoch
    assert card["val_score"] == pytest.approx(float(best["val_loss"]), rel=1e-3)
    assert card["val_median_deg"] == pytest.approx(float(best["val_median_deg"]), rel=1e-3)
    assert all(np.isfinite(float(r[k])) for r in rows for k in ("loss", "cosine", "val_median_deg"))


def test_a_failing_batch_maker_stops_training_with_its_error():
    """The producer thread's exception reaches the training loop instead of leaving it waiting forever."""
    import threading

    from estimator.training import BatchProducer

    def make(step):
        if step == 2:
            raise ValueError("bad crop")
        return step

    q = BatchProducer(make, 5)
    assert [q.get(), q.get()] == [0, 1]
    done = threading.Event()
    err = []

    def consume():
        try:
            q.get()
        except RuntimeError as exc:
            err.append(str(exc))
        done.set()

    threading.Thread(target=consume, daemon=True).start()
    assert done.wait(10), "the loop would hang"
    assert "bad crop" in err[0] and "ValueError" in err[0]


def test_batch_producer_keeps_step_order_with_many_workers():
    import time

    from estimator.training import BatchProducer

    def make(step):
        time.sleep(0.002 * ((7 * step) % 5))  # later steps often finish first
        return step * step

    q = BatchProducer(make, 20, queue_size=3, workers=4)
    assert [q.get() for _ in range(20)] == [s * s for s in range(20)]


def test_device_cpu_trains_exactly_as_auto_here_and_cuda_is_refused_without_a_gpu(panos, tmp_path):
    from dataclasses import replace

    from estimator.core.errors import InputError
    from estimator.training import resolve_device

    cfg = replace(load_train_config(preset="tiny"), epochs=1, steps_per_epoch=3)
    train(replace(cfg, device="cpu"), [panos], tmp_path / "cpu", progress=False, log=lambda m: None)
    card = train(replace(cfg, device="auto"), [panos], tmp_path / "auto", progress=False, log=lambda m: None)
    if torch.cuda.is_available():
        assert card["device"] != "cpu"
        return
    assert card["device"] == "cpu" and "crops/s" in card["throughput"]
    a, b = _weights(tmp_path / "cpu" / "last.pt"), _weights(tmp_path / "auto" / "last.pt")
    assert all(torch.equal(a[k], b[k]) for k in a)
    with pytest.raises(InputError, match="--device cuda"):
        resolve_device("cuda")


def test_resume_refuses_another_configuration(panos, tmp_path):
    from dataclasses import replace

    from estimator.core.errors import InputError

    cfg = replace(load_train_config(preset="tiny"), epochs=2, steps_per_epoch=2)
    train(replace(cfg, max_minutes=1e-9), [panos], tmp_path / "r", progress=False, log=lambda m: None)
    before = (tmp_path / "r" / "config.yaml").read_text()
    with pytest.raises(InputError, match=r"another configuration \(lr differ"):
        train(replace(cfg, lr=0.5), [panos], tmp_path / "r", resume=True, progress=False, log=lambda m: None)
    assert (tmp_path / "r" / "config.yaml").read_text() == before  # nothing overwritten
    train(replace(cfg, workers=1), [panos], tmp_path / "r", resume=True, progress=False, log=lambda m: None)
    assert len(list(csv.DictReader(open(tmp_path / "r" / "log.csv")))) == 2
