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
from estimator.core.errors import InputError, ModelError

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


def read_photo(path: Path, short: int) -> np.ndarray:
    """An sRGB photo as float32 (H, W, 3) in 0..1, decoded as ``sunlit estimate`` decodes frames
    (:func:`estimator.footage.read_image`: EXIF orientation applied, a large JPEG read in draft mode at a reduced
    scale, so a 108 MP photo never sits in memory at full size) and no wider than the network input whose short
    side is ``short``."""
    import warnings

    from PIL import Image, UnidentifiedImageError

    from estimator.footage import read_image

    saved = Image.MAX_IMAGE_PIXELS
    Image.MAX_IMAGE_PIXELS = None  # read_image's own ceiling, with a message that says what to do
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as im:
                w, h = im.size
                if im.getexif().get(0x0112, 1) in (5, 6, 7, 8):
                    w, h = h, w
    except (OSError, UnidentifiedImageError, SyntaxError, ValueError) as exc:
        raise InputError(f"{path}: unreadable image ({exc})") from exc
    finally:
        Image.MAX_IMAGE_PIXELS = saved
    _, net_w = network_shape(h, w, short)
    arr, _ = read_image(Path(path), max(net_w, 1))
    return arr.astype(np.float32) / 255.0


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
    try:
        data = json.loads(card.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"--checkpoint: {card} is not a readable model card ({exc})") from exc
    missing = [k for k in ("input_size", "input") if not isinstance(data, dict) or k not in data]
    if missing:
        raise ModelError(f"--checkpoint: {card} is not an intrinsic model's card (no {', '.join(missing)}); "
                         f"give a `sunlit train intrinsic` run's model.onnx")
    return data


def load(checkpoint: str | Path | None = None) -> IntrinsicModel:
    """The shipped model (``checkpoint`` None), an exported ``.onnx`` with its card, or a ``.pt`` checkpoint."""
    path = SHIPPED if checkpoint is None else Path(checkpoint)
    if path.is_dir():
        raise InputError(f"--checkpoint: {path} is a folder; give the model file in it (model.onnx or best.pt)")
    if not path.is_file():
        if checkpoint is None:
            raise InputError(f"no shipped intrinsic model at {path}; pass --checkpoint (a run's best.pt or model.onnx)")
        raise InputError(f"--checkpoint: {path}: no such file")
    if path.suffix == ".onnx":
        from estimator.core.inference import check_onnx_kind, onnx_session

        try:
            sess = onnx_session(path)  # a truncated or corrupt file: a ModelError in words
        except ModelError as exc:
            raise ModelError(f"--checkpoint: {exc}") from exc
        try:
            check_onnx_kind(sess, path, "intrinsic")
        except ModelError as exc:
            raise ModelError(f"--checkpoint: {exc}") from exc
        return IntrinsicModel(_card_for(path), lambda x: tuple(sess.run(None, {"image": x})), str(path))
    if path.suffix != ".pt":
        raise InputError(f"--checkpoint: {path} is neither a model.onnx nor a best.pt checkpoint")
    import torch  # a missing sunlit[train] extra is the CLI's one-line error

    from estimator.checkpoints import checkpoint_kind
    from estimator.training import load_checkpoint

    from .train import card_of, load_model

    try:
        ck = load_checkpoint(path)
    except Exception as exc:  # torch raises pickle, zip and runtime errors for files that are not checkpoints
        raise ModelError(f"--checkpoint: {path} is not a readable torch checkpoint ({exc})") from exc
    try:
        checkpoint_kind(ck, path, "intrinsic")
    except ModelError as exc:
        raise ModelError(f"--checkpoint: {exc}") from exc
    model, ck = load_model(path)

    def run(x):
        with torch.no_grad():
            return tuple(t.numpy() for t in model(torch.from_numpy(x)))

    return IntrinsicModel(card_of(model, ck["train_config"]), run, str(path))
