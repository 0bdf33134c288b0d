"""Chapter 3: losses, a few training steps, checkpoint reload, ONNX export, eval and decompose."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import torch

from intrinsic.losses import lighting_loss, recon_terms, si_mse
from intrinsic.models import CONFIGS, build

pytestmark = pytest.mark.slow  # Blender, training or the add-on: left out of `make test-fast`


def _triplet(seed=0, n=2, s=16):
    g = torch.Generator().manual_seed(seed)
    A1, A3 = torch.rand(n, 3, s, s, generator=g), torch.rand(n, 3, s, s, generator=g)
    S1, S2 = torch.rand(n, 3, s, s, generator=g) * 2, torch.rand(n, 3, s, s, generator=g) * 2
    return (A1, A1.clone(), A3), (S1, S2, S1.clone()), (A1 * S1, A1 * S2, A3 * S1)


def test_losses_zero_for_perfect_and_grow_for_wrong():
    A, S, I = _triplet()
    assert all(float(v) < 1e-12 for v in recon_terms(A, S, I).values())
    wrong = recon_terms((A[2], A[2], A[0]), S, I)  # predicted A3 for the ref pair and A1 for the third
    assert float(wrong["L1"]) > 0.01 and float(wrong["L4"]) > 0.01
    v = torch.tensor([[0.0, 0.6, -0.8]])
    assert float(lighting_loss(v * 3, v)) == pytest.approx(0.0, abs=1e-7)
    assert float(lighting_loss(-v, v)) == pytest.approx(2.0)
    assert float(si_mse(A[0] * 4, A[0]).max()) < 1e-10  # scale-invariant


def test_supervised_shading_target_matches_the_clipped_reconstruction_target():
    from intrinsic.losses import supervised_shading_target

    g = torch.Generator().manual_seed(1)
    A, S = torch.rand(2, 3, 8, 8, generator=g), torch.rand(2, 3, 8, 8, generator=g) * 40  # sunlit peaks
    t = supervised_shading_target(S, A, 4.0)
    torch.testing.assert_close(A * t, torch.clamp(A * S, max=4.0))  # A x S_target is the clipped image
    assert torch.equal(t[A * S <= 4.0], S[A * S <= 4.0])  # below the white point nothing changes
    assert torch.equal(supervised_shading_target(S, A, 0.0), S)  # unclipped recipes keep the raw passes


def test_local_mse_is_the_mean_of_windowed_scale_invariant_errors():
    from intrinsic.losses import local_mse

    g = torch.Generator().manual_seed(3)
    pred, gt = torch.rand(2, 3, 24, 20, generator=g), torch.rand(2, 3, 24, 20, generator=g)
    mask = (torch.rand(2, 1, 24, 20, generator=g) > 0.3).float()
    w, step = 8, 4
    ref = torch.stack([si_mse(pred[..., y:y + w, x:x + w], gt[..., y:y + w, x:x + w], mask[..., y:y + w, x:x + w])
                       for y in range(0, 24 - w + 1, step) for x in range(0, 20 - w + 1, step)]).mean(dim=0)
    torch.testing.assert_close(local_mse(pred, gt, w, mask), ref, rtol=1e-4, atol=1e-6)
    assert float(local_mse(pred * 3, pred, w, mask).max()) < 1e-6  # scale-invariant per window
    assert float(local_mse(gt, gt, 64).max()) < 1e-6  # a window larger than the image


@pytest.mark.parametrize("name", list(CONFIGS))
def test_models_forward(name):
    m = build(name).eval()
    s = m.cfg.input_size if name in ("tiny", "compact", "compact-autoencoder") else 64
    with torch.no_grad():
        a, sh, v = m(torch.rand(1, 3, s, s))
    assert a.shape == sh.shape == (1, 3, s, s) and v.shape == (1, 3)
    assert float(a.min()) >= 0 and float(a.max()) <= 1 and float(sh.min()) >= 0


def test_input_size_switch():
    from estimator.core.errors import InputError

    m = build("compact", 64).eval()
    with torch.no_grad():
        a, _, v = m(torch.rand(2, 3, 64, 64))
    assert m.cfg.input_size == 64 and a.shape == (2, 3, 64, 64) and v.shape == (2, 3)
    with pytest.raises(InputError, match="multiple of 16"):
        build("compact", 100)


def test_few_steps_reduce_the_loss():
    from intrinsic.losses import total_loss

    torch.manual_seed(0)
    m = build("tiny")
    opt = torch.optim.Adam(m.parameters(), 3e-3)
    A, S, I = _triplet(1, 2, 32)
    sun = [torch.nn.functional.normalize(torch.tensor([[0.3, 0.5, -0.8]] * 2), dim=1)] * 3
    losses = []
    for _ in range(30):
        outs = [m(x) for x in I]
        t = total_loss([o[0] for o in outs], [o[1] for o in outs], list(I), [o[2] for o in outs], sun)
        opt.zero_grad()
        t["total"].backward()
        opt.step()
        losses.append(t["total"].item())
    assert losses[-1] < 0.7 * losses[0]


def test_onnx_export_matches_torch(tmp_path):
    from intrinsic.train import export_onnx

    for name in ("tiny", "compact"):
        assert export_onnx(build(name), tmp_path / f"{name}.onnx") < 1e-4


@pytest.fixture(scope="module")
def triplets(tmp_path_factory):
    from datagen.config import load_config
    from datagen.render import render_dataset

    root = tmp_path_factory.mktemp("trip")
    p = root / "c.yaml"
    p.write_text("scene: {kind: primitive, objects: [3, 4]}\nimage: {width: 32, height: 32, samples: 2}\n")
    render_dataset(load_config(p), root / "ds", count=11, seed=5, progress=False)
    return root / "ds"


def test_targets_clip_at_the_white_point_and_mirror_keeps_triplets_consistent(triplets):
    from intrinsic.data import collate, find_triplets, load_triplet, mirror

    f = find_triplets([triplets])[0]
    raw, t = load_triplet(f, 32, clip=0.0), load_triplet(f, 32, clip=0.5)
    for a, b in zip(raw["I"], t["I"]):
        np.testing.assert_array_equal(b, np.minimum(a, 0.5))
    assert max(float(a.max()) for a in raw["I"]) > 0.5  # the clip did cut something
    m = mirror(raw)
    np.testing.assert_array_equal(m["x"][1], raw["x"][1][..., ::-1])
    np.testing.assert_array_equal(m["mask"], raw["mask"][..., ::-1])
    for s0, s1 in zip(raw["sun"], m["sun"]):
        np.testing.assert_allclose(s1, s0 * [-1, 1, 1])
    back = mirror(m)
    assert all(np.array_equal(a, b) for k in ("x", "I", "A", "S") for a, b in zip(back[k], raw[k]))
    # the three views flip together: ground-truth cross-reconstruction is as good mirrored as not
    for item in (raw, m):
        b = collate([item])
        err = recon_terms([a * b["mask"] for a in b["A"]], [s * b["mask"] for s in b["S"]],
                          [i * b["mask"] for i in b["I"]])
        item["err"] = {k: float(v) for k, v in err.items()}
    assert raw["err"] == pytest.approx(m["err"], rel=1e-5, abs=1e-9)


def test_train_resume_eval_decompose(triplets, tmp_path):
    base = [sys.executable, "-m", "estimator.cli"]
    run = tmp_path / "run"
    r = subprocess.run(base + ["train", "intrinsic", "--preset", "tiny", "--data", str(triplets), "--out", str(run)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert len((run / "log.csv").read_text().splitlines()) == 3  # header + 2 epochs
    summary = json.loads((run / "summary.json").read_text())
    assert (run / "model.onnx").is_file() and summary["onnx_max_abs_diff"] < 1e-4
    from intrinsic.train import load_model

    from estimator.training import load_checkpoint

    m1, best = load_model(run / "best.pt")
    last = load_checkpoint(run / "last.pt")
    history = last["early_stopping"]["history"]  # each epoch's validation score, at full precision
    assert len(history) == 2 and best["state"]["epoch"] == 1 + int(np.argmin(history))  # the best epoch's weights
    same = all(torch.equal(v, last["model"][k]) for k, v in best["model"].items())
    assert same == (best["state"]["epoch"] == last["state"]["epoch"])  # best.pt is last.pt only when last was best
    fresh = build(best["model_config"], best["train_config"].get("input_size", 0)).eval()
    x = torch.rand(1, 3, 32, 32)
    with torch.no_grad():  # the reloaded weights are the trained ones, not a fresh network's
        assert not all(torch.allclose(a, b) for a, b in zip(m1(x), fresh(x)))
    card = json.loads((run / "model.json").read_text())
    assert card["input_size"] == m1.cfg.input_size and card["training"]["train_triplets"] == summary["train_triplets"]
    assert "validation" not in card
    r = subprocess.run(base + ["eval", "intrinsic", "--checkpoint", str(run / "best.pt"), "--data", str(triplets),
                               "--out", str(tmp_path / "ev"), "--record-card"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    bare = tmp_path / "bare"  # a checkpoint without its run's card: refused before the evaluation, not after it
    bare.mkdir()
    shutil.copy(run / "best.pt", bare / "best.pt")
    r2 = subprocess.run(base + ["eval", "intrinsic", "--checkpoint", str(bare / "best.pt"), "--data", str(triplets),
                                "--out", str(tmp_path / "ev2"), "--record-card"], capture_output=True, text=True)
    assert r2.returncode == 2 and "--record-card: no card" in r2.stderr and "Traceback" not in r2.stderr, r2.stderr
    assert not (tmp_path / "ev2").exists() and "intrinsic model" not in r2.stdout
    rep = json.loads((tmp_path / "ev/report.json").read_text())
    # three disjoint splits: indices 0 and 10 validate (they pick best.pt), 5 tests, the rest train
    assert rep["ds/validation"]["triplets"] == 2 and rep["ds/test"]["triplets"] == 1
    assert "albedo_si_mse" in rep["ds/train"] and summary["train_triplets"] == rep["ds/train"]["triplets"]
    assert f"mean-sun baseline median {rep['ds/test']['sun_mean_baseline']['median']:.2f}" in r.stdout
    suns = {int(f.parent.parent.name.split("_")[1]): json.loads(f.read_text())["sun_camera"]
            for f in triplets.glob("triplet_*/ref/meta.json")}
    mean = np.mean([v for i, v in suns.items() if i % 10 not in (0, 5)], axis=0)
    cos = [np.dot(v, mean) / np.linalg.norm(mean) for i, v in suns.items() if i % 10 == 5]
    expected = np.median(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    assert rep["ds/test"]["sun_mean_baseline"]["median"] == pytest.approx(expected, abs=1e-3)
    assert (tmp_path / "ev/grid_ds_test.png").is_file()
    bands = rep["ds/train"]["sun_by_elevation"]
    assert sum(b["n"] for b in bands.values()) == rep["ds/train"]["triplets"] and "sun by elevation" in r.stdout
    assert (tmp_path / "ev/cumulative_error.png").is_file() and (tmp_path / "ev/training_curves.png").is_file()
    img = next(triplets.glob("triplet_*/ref/image.png"))
    r = subprocess.run(base + ["decompose", str(img), "--checkpoint", str(run / "best.pt"), "--out", str(tmp_path / "d")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "d/image_albedo.exr").is_file() and (tmp_path / "d/image_shading.png").is_file()
    card = json.loads((run / "model.json").read_text())  # the eval's figures, recorded
    assert card["test"]["ds"]["sun"]["median"] == rep["ds/test"]["sun"]["median"]
    assert card["validation"]["ds"]["triplets"] == 2 and card["input"] == "linear"
    # the exported model.onnx (beside its card) decomposes as best.pt does
    r = subprocess.run(base + ["decompose", str(img), "--checkpoint", str(run / "model.onnx"), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    from estimator.exr import read_exr

    for name in ("image_albedo.exr", "image_shading.exr"):
        np.testing.assert_allclose(read_exr(tmp_path / "o" / name), read_exr(tmp_path / "d" / name), atol=1e-4)
    sun_pt = json.loads((tmp_path / "d/decompose.json").read_text())[0]["sun_camera"]
    sun_onnx = json.loads((tmp_path / "o/decompose.json").read_text())[0]["sun_camera"]
    np.testing.assert_allclose(sun_onnx, sun_pt, atol=1e-4)
