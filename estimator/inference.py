"""Running the single-image network: ONNX Runtime (the default, what ships) or torch (optional).

The shipped default model lives in ``estimator/assets/`` with a JSON card beside it (input size, the recipe
and the figures measured when it was trained).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .errors import ModelError

ASSETS = Path(__file__).with_name("assets")
DEFAULT_MODEL = ASSETS / "sunnet-compact.onnx"
SHIPPED = {"four-stage": DEFAULT_MODEL, "e2e": ASSETS / "e2e-compact.onnx"}


def shipped_model(method: str) -> Path | None:
    """The shipped model file of a method, or None when this version ships none."""
    p = SHIPPED.get(method)
    return p if p is not None and p.is_file() else None


def fusion_card_path() -> Path:
    return ASSETS / "fusion.json"


def fusion_card() -> dict:
    """The fusion's card (calibration, validation and test figures), ``{}`` when none ships."""
    card = fusion_card_path()
    if not card.is_file():
        return {}
    try:
        return json.loads(card.read_text())
    except json.JSONDecodeError as exc:
        raise ModelError(f"{card}: unreadable fusion card ({exc})") from exc


def auto_method() -> str:
    """``--method auto``: ``fused`` when the fusion card (``assets/fusion.json``) records test figures in
    which the fused estimator's median beats both networks alone; otherwise the network choice below."""
    figs = fusion_card().get("test_figures") or {}
    if figs:
        fused = [v["median"] for k, v in figs.items() if k.startswith("fused") and "median" in v]
        nets = [figs[k]["median"] for k in ("four-stage", "e2e") if "median" in figs.get(k, {})]
        if fused and nets and min(fused) < min(nets):
            return "fused"
    return auto_network()


def auto_network() -> str:
    """The end-to-end model when it ships and its card's test figures (``test``, written by ``sunlit eval
    estimator --method fused --record-fusion-card test``) show a lower median error than the four-stage
    card's for both moving and static cameras, so that auto never trades a loss on one kind of footage for a
    gain on another; otherwise four-stage. Without test figures in both cards: four-stage."""
    fs, e2e = shipped_model("four-stage"), shipped_model("e2e")
    if e2e is None or fs is None:
        return "four-stage" if fs is not None or e2e is None else "e2e"
    a, b = (model_card(p).get("test", {}).get("by_group", {}) for p in (e2e, fs))
    kinds = [k for k in ("moving camera", "static camera") if k in a and k in b] or [k for k in ("all",) if k in a and k in b]
    if not kinds:
        return "four-stage"
    return "e2e" if all(a[k]["median"] < b[k]["median"] for k in kinds) else "four-stage"


def model_method(path: str | Path) -> str:
    """``e2e`` or ``four-stage``: which estimator a model file (.onnx with its card, or a .pt checkpoint) is for."""
    path = Path(path)
    if path.suffix == ".pt":
        import torch

        try:
            ck = torch.load(path, map_location="cpu", weights_only=False)
        except Exception as exc:
            raise ModelError(f"{path}: not a readable checkpoint ({exc})") from exc
        return "e2e" if (ck.get("card") or {}).get("kind") == "e2e" else "four-stage"
    return "e2e" if model_card(path).get("kind") == "e2e" else "four-stage"


def model_card(path: Path) -> dict:
    card = Path(path).with_suffix(".json")
    if card.is_file():
        try:
            return json.loads(card.read_text())
        except json.JSONDecodeError as exc:
            raise ModelError(f"{card}: unreadable model card ({exc})") from exc
    return {}


def onnx_session(path: Path, threads: int = 0):
    """An ONNX Runtime CPU session of ``path``, with a clear error for a missing or corrupt file."""
    import onnxruntime as ort

    if not Path(path).is_file():
        raise ModelError(f"model file {path} does not exist")
    opts = ort.SessionOptions()
    if threads:
        opts.intra_op_num_threads = int(threads)
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types for corrupt files
        raise ModelError(f"model file {path} is not a valid ONNX model ({exc})") from exc


class OnnxSunNet:
    """ONNX Runtime session of an exported SunNet: ``predict((N, 3, S, S) float32) -> (N, 3)``."""

    def __init__(self, path: str | Path | None = None, threads: int = 0):
        self.path = Path(path) if path else DEFAULT_MODEL
        self.session = onnx_session(self.path, threads)
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        shape = inp.shape
        self.card = model_card(self.path)
        self.input_size = int(self.card.get("input_size") or shape[-1])
        self.name = self.card.get("name", self.path.stem)

    def predict(self, batch: np.ndarray) -> np.ndarray:
        out = []
        for i in range(0, len(batch), 64):
            out.append(self.session.run(None, {self.input_name: np.ascontiguousarray(batch[i:i + 64], np.float32)})[0])
        return np.concatenate(out, axis=0).astype(np.float64)


class TorchSunNet:
    """A torch SunNet from a training checkpoint (``RUN_DIR/best.pt``)."""

    def __init__(self, checkpoint: str | Path, threads: int = 0):
        import torch

        from .models import build_sunnet

        self.path = Path(checkpoint)
        try:
            ck = torch.load(self.path, map_location="cpu", weights_only=False)
        except Exception as exc:
            raise ModelError(f"{self.path}: not a readable checkpoint ({exc})") from exc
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


def load_model(path: str | Path | None = None, threads: int = 0):
    """ONNX for ``.onnx`` files (and the default), torch for ``.pt`` checkpoints."""
    if path and str(path).endswith(".pt"):
        return TorchSunNet(path, threads)
    return OnnxSunNet(path, threads)


def export_onnx(model, path: str | Path, input_size: int) -> Path:
    import torch

    model.eval()
    path = Path(path)
    dummy = torch.rand(2, 3, input_size, input_size)
    torch.onnx.export(model, dummy, str(path), input_names=["crops"], output_names=["sun"],
                      dynamic_axes={"crops": {0: "n"}, "sun": {0: "n"}}, opset_version=17, dynamo=False)
    return path
