"""The intrinsic model at inference: the shipped ONNX network (``intrinsic/assets/``), any exported
``model.onnx`` beside its ``model.json`` card, or a torch checkpoint (``.pt``, needs ``sunlit[train]``).

One preparation for all three, as in training (``data.py``): a linear image is scaled so that its mean
luminance is 0.18 and clipped at the model's white point; an sRGB photo is decoded to linear first, or fed as
it is to a model trained on sRGB inputs; then it is resampled so that its short side is the model's input
size and its long side the nearest multiple of 16 that keeps the aspect ratio (at most 4:1), so a 16:9 frame
comes out 16:9 (the network is fully convolutional up to its mean-pooled sun head).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from estimator.core.crops import resample, srgb_decode, srgb_encode
from estimator.core.errors import InputError

from .data import exposure_scale, input_white

ASSETS = Path(__file__).parent / "assets"
SHIPPED = ASSETS / "intrinsic-compact.onnx"


class IntrinsicModel:
    """``predict(x)`` on N x 3 x H x W network inputs gives (albedo, shading, sun) as numpy arrays."""

    def __init__(self, card: dict, run, source: str):
        self._run, self.source = run, source
        self.input_size = int(card["input_size"])
        self.input = card["input"]
        self.clip = float(card.get("clip", 0.0))

    def predict(self, x: np.ndarray):
        return self._run(np.ascontiguousarray(x, dtype=np.float32))

    def prepare(self, image: np.ndarray, linear: bool) -> np.ndarray:
        """The 3 x h x w network input (``network_shape``) for an H x W x 3 image (linear radiance, or sRGB in
        0..1)."""
        white = input_white(self.clip)

        def exposed(lin):  # without a geometry mask: the whole image's mean
            return np.clip(lin * exposure_scale(lin), 0, white).astype(np.float32)

        if linear:
            x = exposed(image[..., :3])
            if self.input == "srgb":
                x = srgb_encode(x).astype(np.float32)
        else:
            x = image[..., :3].astype(np.float32)
            if self.input != "srgb":
                x = exposed(srgb_decode(x))
        h, w = network_shape(x.shape[0], x.shape[1], self.input_size)
        return resample(x, w, h).transpose(2, 0, 1).astype(np.float32)


def network_shape(height: int, width: int, short: int, multiple: int = 16, max_ratio: float = 4.0) -> tuple[int, int]:
    """(h, w) for an image of ``height`` x ``width``: the short side ``short``, the long side the multiple of
    ``multiple`` nearest to the same aspect ratio, capped at ``max_ratio`` times the short side."""
    ratio = min(max(height, width) / max(min(height, width), 1), max_ratio)
    long = max(multiple, int(round(short * ratio / multiple)) * multiple)
    return (short, long) if width >= height else (long, short)


def _card_for(onnx_path: Path) -> dict:
    card = onnx_path.with_suffix(".json")
    if not card.is_file():
        raise InputError(f"--checkpoint: {onnx_path} has no card {card.name} beside it (written by sunlit train intrinsic)")
    return json.loads(card.read_text())


def load(checkpoint: str | Path | None = None) -> IntrinsicModel:
    """The shipped model (``checkpoint`` None), an exported ``.onnx`` with its card, or a ``.pt`` checkpoint."""
    path = SHIPPED if checkpoint is None else Path(checkpoint)
    if not path.is_file():
        if checkpoint is None:
            raise InputError(f"no shipped intrinsic model at {path}; pass --checkpoint (a run's best.pt or model.onnx)")
        raise InputError(f"--checkpoint: {path}: no such file")
    if path.suffix == ".onnx":
        import onnxruntime as ort

        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        return IntrinsicModel(_card_for(path), lambda x: tuple(sess.run(None, {"image": x})), str(path))
    import torch  # a missing sunlit[train] extra is the CLI's one-line error

    from .train import card_of, load_model

    model, ck = load_model(path)

    def run(x):
        with torch.no_grad():
            return tuple(t.numpy() for t in model(torch.from_numpy(x)))

    return IntrinsicModel(card_of(model, ck["train_config"]), run, str(path))
