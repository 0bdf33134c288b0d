"""The shipped intrinsic model: `sunlit decompose photo` works out of the box, without torch (the base
install), and its card carries the figures of the recipe that made it."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
FRAME = ROOT / "tests/data/footage/seq_000000/frame_00/image.png"
CARD = ROOT / "intrinsic/assets/intrinsic-compact.json"

BLOCK_TORCH = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("torch", "torchvision", "onnx", "bpy"):
            raise ImportError("blocked: " + name)
sys.meta_path.insert(0, Block())
from estimator.cli import main
sys.exit(main(sys.argv[1:]))
"""


def _sunlit(*args):
    return subprocess.run([sys.executable, "-c", BLOCK_TORCH, *map(str, args)], capture_output=True, text=True, cwd=ROOT)


def test_decompose_runs_the_shipped_model_without_torch(tmp_path):
    from estimator.exr import read_exr
    from intrinsic.infer import load

    r = _sunlit("decompose", FRAME, "--out", tmp_path / "d")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "intrinsic-compact.onnx" in r.stdout
    res = json.loads((tmp_path / "d/decompose.json").read_text())
    sun = np.asarray(res[0]["sun_camera"])
    assert sun.shape == (3,) and abs(np.linalg.norm(sun) - 1) < 1e-6
    A, S = read_exr(tmp_path / "d/image_albedo.exr")[..., :3], read_exr(tmp_path / "d/image_shading.exr")[..., :3]
    model = load()
    assert A.shape == S.shape == (model.input_size, 176, 3)  # the 320 x 240 frame keeps its 4:3
    assert 0 <= A.min() and A.max() <= 1 and S.min() >= 0
    # what Eq. 3.1 trained: albedo x shading gives the exposed input back
    from PIL import Image

    x = model.prepare(np.asarray(Image.open(FRAME).convert("RGB"), dtype=np.float32) / 255.0, linear=False)
    recon = A * S
    target = x.transpose(1, 2, 0)
    rel = float(np.mean((recon - target) ** 2) / np.mean(target ** 2))
    assert rel < 0.1, rel
    for name in ("image_albedo.png", "image_shading.png"):
        assert (tmp_path / "d" / name).is_file()


def test_the_shipped_card_has_validation_and_test_figures():
    card = json.loads(CARD.read_text())
    assert card["input"] in ("linear", "srgb") and card["input_size"] % 16 == 0
    assert card["training"]["train_triplets"] >= 500 and card["training"]["best_epoch"] >= 1
    for split in ("validation", "test"):
        assert set(card[split]) == {"tri-prim", "tri-real"}
        for block in card[split].values():
            assert block["triplets"] > 0 and 0 < block["sun"]["median"] < 90
    import onnxruntime as ort

    sess = ort.InferenceSession(str(CARD.with_suffix(".onnx")), providers=["CPUExecutionProvider"])
    assert sess.get_inputs()[0].shape[2:] == ["height", "width"]  # any multiple of 16, as prepare() gives
    a, s, v = sess.run(None, {"image": np.zeros((2, 3, card["input_size"], card["input_size"] + 32), np.float32)})
    assert a.shape == s.shape == (2, 3, card["input_size"], card["input_size"] + 32) and v.shape == (2, 3)
    assert [o.name for o in sess.get_outputs()] == ["albedo", "shading", "sun"]


def test_network_shape_keeps_the_aspect_ratio():
    from intrinsic.infer import network_shape

    assert network_shape(1080, 1920, 128) == (128, 224) and network_shape(1920, 1080, 128) == (224, 128)
    assert network_shape(128, 128, 128) == (128, 128) and network_shape(10, 1000, 128) == (128, 512)  # 4:1 at most
    assert all(v % 16 == 0 for v in network_shape(333, 777, 288))


def test_an_onnx_checkpoint_without_its_card_is_a_one_line_error(tmp_path):
    lone = tmp_path / "model.onnx"
    lone.write_bytes(CARD.with_suffix(".onnx").read_bytes())
    r = _sunlit("decompose", FRAME, "--checkpoint", lone, "--out", tmp_path / "d")
    assert r.returncode != 0
    assert r.stderr.strip().count("\n") == 0 and "model.json" in r.stderr
    r = _sunlit("decompose", tmp_path / "missing.png", "--out", tmp_path / "e")
    assert r.returncode != 0 and "no such image" in r.stderr and r.stderr.strip().count("\n") == 0


@pytest.mark.parametrize("linear", [True, False])
def test_prepare_matches_training_exposure(linear):
    """A linear image is scaled to mean luminance 0.18 and clipped at the white point, as in training."""
    from estimator.core.crops import srgb_encode
    from intrinsic.infer import load

    model = load()
    rng = np.random.default_rng(0)
    lin = rng.uniform(0, 5, (40, 60, 3)).astype(np.float32)
    x = model.prepare(lin if linear else srgb_encode(np.clip(lin / lin.max(), 0, 1)), linear=linear)
    assert x.shape == (3, model.input_size, model.input_size * 3 // 2)  # 60 x 40 keeps its 3:2
    if model.input == "linear":
        assert x.max() <= model.clip + 1e-6
        lum = 0.2126 * x[0] + 0.7152 * x[1] + 0.0722 * x[2]
        assert 0.1 < lum.mean() < 0.2  # 0.18 before clipping and resampling
