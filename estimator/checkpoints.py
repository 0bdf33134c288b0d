"""Training checkpoints (``RUN_DIR/best.pt``) as estimators, and the ONNX export of a trained network: the
torch side of :mod:`estimator.core.inference` and :mod:`estimator.core.e2e`, which never import torch.

``sunlit estimate --model``, ``sunlit eval`` and the trainers come through here, so a ``.pt`` file works
wherever an ``.onnx`` file does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .core.e2e import OnnxE2ENet
from .core.e2e import load_e2e_model as load_onnx_e2e_model
from .core.errors import ModelError
from .core.inference import load_model as load_onnx_model
from .core.inference import model_method as onnx_model_method

KIND_NAMES = {"four-stage": "the four-stage single-image sun network", "e2e": "the end-to-end sun model",
              "intrinsic": "the intrinsic-decomposition network (sunlit decompose)"}


def checkpoint_kind(ck, path, want: str | None = None) -> str:
    """``four-stage``, ``e2e`` or ``intrinsic``: which network a loaded training checkpoint holds. A ModelError in
    words when it is no sunlit checkpoint (a saved tensor, a torch file without a model configuration) or, with
    ``want``, another network than that."""
    if not isinstance(ck, dict):
        raise ModelError(f"model file {path} holds a saved {type(ck).__name__}, not a sunlit training checkpoint "
                         f"(a run's best.pt)")
    if "model" not in ck or "model_config" not in ck:
        raise ModelError(f"model file {path} is a torch file without a model configuration ('model_config') or "
                         f"weights ('model'): not a sunlit training checkpoint (a run's best.pt)")
    if (ck.get("card") or {}).get("kind") == "e2e":
        kind = "e2e"
    elif "w_recon" in (ck.get("train_config") or {}):
        kind = "intrinsic"
    else:
        kind = "four-stage"
    if want and kind != want:
        hint = {"e2e": " (pass --method e2e)", "four-stage": " (pass --method four-stage)"}.get(kind, "")
        raise ModelError(f"model file {path} holds {KIND_NAMES[kind]}, not {KIND_NAMES[want]}"
                         f"{hint if want != 'intrinsic' else ''}")
    return kind


def _not_a_folder(path) -> None:
    if Path(path).is_dir():
        raise ModelError(f"model file {path} is a folder; give the model file in it (best.pt or model.onnx)")


def load_checkpoint(path, what: str = "training checkpoint") -> dict:
    """:func:`estimator.training.load_checkpoint` (imported here only when a .pt file is read)."""
    from .training import load_checkpoint as _load

    return _load(path, what)


class TorchSunNet:
    """A torch SunNet from a training checkpoint (``RUN_DIR/best.pt``)."""

    def __init__(self, checkpoint: str | Path, threads: int = 0):
        import torch

        from .models import build_sunnet

        self.path = Path(checkpoint)
        ck = load_checkpoint(self.path, "checkpoint")
        checkpoint_kind(ck, self.path, "four-stage")
        self.model = build_sunnet(ck["model_config"])
        self.model.load_state_dict(ck["model"])
        self.model.eval()
        self.input_size = self.model.cfg.input_size
        self.name = f"{self.path.parent.name}/{self.path.name}"
        self.card = {}
        if threads:
            torch.set_num_threads(int(threads))

    def predict(self, batch: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            return self.model(torch.from_numpy(np.ascontiguousarray(batch, np.float32))).double().numpy()


class TorchE2ENet(OnnxE2ENet):
    """A torch end-to-end model from a training checkpoint (``RUN_DIR/best.pt``)."""

    def __init__(self, checkpoint: str | Path, threads: int = 0):
        import torch

        from .models import build_e2e

        self.path = Path(checkpoint)
        ck = load_checkpoint(self.path, "end-to-end checkpoint")
        try:
            self.card = ck["card"]
        except (KeyError, TypeError) as exc:
            raise ModelError(f"{self.path}: not a readable end-to-end checkpoint ({exc})") from exc
        self.model = build_e2e(ck["model_config"])
        self.model.load_state_dict(ck["model"])
        self.model.eval()
        if threads:
            torch.set_num_threads(int(threads))
        self._setup_from_card()
        self.name = f"{self.path.parent.name}/{self.path.name}"

    def predict(self, crops, posenc):
        import torch

        with torch.no_grad():
            return self.model(torch.from_numpy(np.ascontiguousarray(crops[None], np.float32)),
                              torch.from_numpy(np.ascontiguousarray(posenc[None], np.float32)))[0].double().numpy()


def load_model(path: str | Path | None = None, threads: int = 0):
    """The four-stage network: torch for a ``.pt`` checkpoint, ONNX Runtime otherwise (and the shipped one)."""
    if path:
        _not_a_folder(path)
    if path and str(path).endswith(".pt"):
        return TorchSunNet(path, threads)
    return load_onnx_model(path, threads)


def load_e2e_model(path: str | Path | None = None, threads: int = 0):
    """The end-to-end model: torch for a ``.pt`` checkpoint, ONNX Runtime otherwise (and the shipped one)."""
    if path:
        _not_a_folder(path)
    if path and str(path).endswith(".pt"):
        return TorchE2ENet(path, threads)
    return load_onnx_e2e_model(path, threads)


def model_method(path: str | Path) -> str:
    """``e2e`` or ``four-stage``: which estimator a model file (.onnx with its card, or a .pt checkpoint) is for."""
    path = Path(path)
    _not_a_folder(path)
    if path.suffix == ".pt":
        if not path.is_file():
            raise ModelError(f"model file {path} does not exist")
        ck = load_checkpoint(path, "checkpoint")
        kind = checkpoint_kind(ck, path)
        if kind == "intrinsic":
            raise ModelError(f"model file {path} holds {KIND_NAMES['intrinsic']}, not a sun estimator")
        return kind
    return onnx_model_method(path)


def export_onnx(model, path: str | Path, input_size: int) -> Path:
    import torch

    model.eval()
    path = Path(path)
    dummy = torch.rand(2, 3, input_size, input_size)
    torch.onnx.export(model, dummy, str(path), input_names=["crops"], output_names=["sun"],
                      dynamic_axes={"crops": {0: "n"}, "sun": {0: "n"}}, opset_version=17, dynamo=False)
    return path


def init_weights(model, path: str | Path, expect: str, example_inputs: tuple, calibration_batches=()) -> dict:
    """Start ``model`` from a trained network of the same config (a trainer's ``init_from``): a run's ``.pt``
    checkpoint, or an exported ``.onnx`` file with its card beside it (a shipped model, which exists only as
    ONNX: its weights are rebuilt by :func:`estimator.models.from_onnx.load_onnx_weights` and its BatchNorms
    given the statistics of ``calibration_batches``). ``expect`` is the card name the model must have
    (``sunnet-compact``, ``e2e-compact``). Returns {"init_from": record for the new card, "card": the source's
    card}; a file that is not such a network is a one-line ModelError."""
    import hashlib
    import json


    path = Path(path)
    if not path.is_file():
        raise ModelError(f"init_from: {path} does not exist")
    record = {"path": str(path), "sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
    if path.suffix == ".pt":
        ck = load_checkpoint(path)
        try:
            state, card = ck["model"], dict(ck.get("card") or {})
            name = card.get("name") or f"sunnet-{ck['model_config']}"
        except Exception as exc:
            raise ModelError(f"init_from: {path} is not a readable training checkpoint ({exc})") from exc
        if name != expect:
            raise ModelError(f"init_from: {path} holds {name}, this run trains {expect}")
        try:
            model.load_state_dict(state)
        except RuntimeError as exc:
            raise ModelError(f"init_from: {path} does not fit {expect} ({str(exc).splitlines()[0]})") from exc
        return {"init_from": record, "card": card}
    if path.suffix != ".onnx":
        raise ModelError(f"init_from: {path} is neither a .pt checkpoint nor an .onnx model")
    card_path = path.with_suffix(".json")
    if not card_path.is_file():
        raise ModelError(f"init_from: {path} has no card ({card_path.name}) beside it")
    card = json.loads(card_path.read_text())
    if card.get("name") != expect:
        raise ModelError(f"init_from: {path} holds {card.get('name')}, this run trains {expect}")
    from .models.from_onnx import calibrate_batchnorm, load_onnx_weights

    check = load_onnx_weights(model, path, example_inputs)
    record.update(onnx_max_abs_diff=check["max_abs_diff"],
                  batchnorms_calibrated=calibrate_batchnorm(model, calibration_batches))
    return {"init_from": record, "card": card}
