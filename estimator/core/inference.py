"""Running the shipped networks with ONNX Runtime, their cards, and ``--method auto``.

The shipped default model lives in ``estimator/assets/`` with a JSON card beside it (input size, the recipe
and the figures measured when it was trained).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .errors import ModelError

ASSETS = Path(__file__).resolve().parent.parent / "assets"  # estimator/assets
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


_SHADOW_EDGES: dict = {}


def shadow_edge_classifier() -> dict | None:
    """The cast-shadows cue's edge classifier card (``assets/shadow_edges.json``, ``sunlit train
    shadow-edges``), or None when none ships (the cue then keeps its colour rule); read once."""
    card = ASSETS / "shadow_edges.json"
    if card not in _SHADOW_EDGES:
        try:
            c = json.loads(card.read_text()) if card.is_file() else None
        except json.JSONDecodeError as exc:
            raise ModelError(f"{card}: unreadable shadow-edge classifier ({exc})") from exc
        if c is not None:  # the weights as arrays once, not from nested lists at every frame
            c = {**c, "mean": np.asarray(c["mean"]), "scale": np.asarray(c["scale"]),
                 "layers": [{"W": np.asarray(L["W"]), "b": np.asarray(L["b"])} for L in c["layers"]]}
        _SHADOW_EDGES[card] = c
    return _SHADOW_EDGES[card]


DEFAULT_METHODS = ("fused", "e2e", "four-stage")  # what a fusion card's ``default_method`` may name


def method_score_deg(figures: dict) -> float:
    """The shipping rule's score of one method's figures (lower is better): the mean of the median and the
    mean sequence error in degrees. The median alone of a hundred sequences jumps by degrees between close
    settings; the mean alone is ruled by a few sequences that every method gets wrong."""
    return 0.5 * (float(figures["median"]) + float(figures["mean"]))


def choose_default_method(validation_figures: dict, fused_key: str = "fused (e2e)") -> str:
    """The rule that picks what ``--method auto`` runs, from the *validation* figures of a fusion card (the
    test split is reported, never chosen on): the method of :data:`DEFAULT_METHODS` with the lowest
    :func:`method_score_deg`; ``fused`` is scored by the fusion with the card's network (``fused_key``). A
    method must also beat the naive rule where the card has it, or it is not eligible; a tie goes to the
    method listed first. ``ModelError`` when no method is eligible: then nothing should ship as the default."""
    keys = {"fused": fused_key, "e2e": "e2e", "four-stage": "four-stage"}
    naive = validation_figures.get("naive rule")
    bar = method_score_deg(naive) if naive and naive.get("n") else float("inf")
    scored = []
    for rank, method in enumerate(DEFAULT_METHODS):
        figs = validation_figures.get(keys[method]) or {}
        if figs.get("n") and "median" in figs and "mean" in figs and method_score_deg(figs) < bar:
            scored.append((method_score_deg(figs), rank, method))
    if not scored:
        raise ModelError("no method's validation figures beat the naive rule: no default to ship")
    return min(scored)[2]


def auto_method() -> str:
    """``--method auto``: the ``default_method`` that the fusion card (``assets/fusion.json``) names, chosen
    on validation by :func:`choose_default_method` when the card was proposed and committed by a person.
    Without such a card: the four-stage network where it ships, else e2e. A named network that does not ship
    falls back the same way."""
    name = fusion_card().get("default_method")
    if name is not None and name not in DEFAULT_METHODS:
        raise ModelError(f"{fusion_card_path()}: default_method {name!r} is not one of {', '.join(DEFAULT_METHODS)}")
    if name == "fused" or (name and shipped_model(name) is not None):
        return name
    return "four-stage" if shipped_model("four-stage") is not None or shipped_model("e2e") is None else "e2e"


def model_method(path: str | Path) -> str:
    """``e2e`` or ``four-stage``: which estimator an .onnx model file is for (from its card). Training
    checkpoints (.pt) need torch: :func:`estimator.checkpoints.model_method` reads those."""
    path = Path(path)
    if path.suffix == ".pt":
        raise ModelError(f"{path}: a training checkpoint needs torch (the sunlit[train] extra); pass the run's "
                         "model.onnx instead")
    return "e2e" if model_card(path).get("kind") == "e2e" else "four-stage"


from .defaults import CROPS_PER_FRAME, WORK_WIDTH  # noqa: E402, F401  (written once, in defaults.py)


def card_work_width(model) -> int:
    """The width a model's frames are cut to (its card's ``work_width``; ``WORK_WIDTH`` for the shipped models)."""
    return int((getattr(model, "card", None) or {}).get("work_width", WORK_WIDTH))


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

    if Path(path).is_dir():
        raise ModelError(f"model file {path} is a folder; give the model file in it (model.onnx or best.pt)")
    if not Path(path).is_file():
        raise ModelError(f"model file {path} does not exist")
    opts = ort.SessionOptions()
    if threads:
        opts.intra_op_num_threads = int(threads)
    # idle pool threads sleep instead of spinning: one estimate runs a few small graphs, and spinning threads
    # took CPU from the numpy work between them (the same results; 40 % less wall time on 2 busy cores)
    opts.add_session_config_entry("session.intra_op.allow_spinning", "0")
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own exception types for corrupt files
        raise ModelError(f"model file {path} is not a valid ONNX model ({exc})") from exc


# what each of the project's ONNX networks takes: its input names (estimator/checkpoints.py, intrinsic/train.py)
ONNX_INPUTS = {"four-stage": ("crops",), "e2e": ("crops", "posenc"), "intrinsic": ("image",)}
ONNX_KIND_NAMES = {"four-stage": "the four-stage single-image sun network", "e2e": "the end-to-end sun model",
                   "intrinsic": "the intrinsic-decomposition network (sunlit decompose)"}


def onnx_kind(session) -> str | None:
    """Which of the project's networks an ONNX Runtime session runs, from its input names (None: none of them)."""
    names = tuple(i.name for i in session.get_inputs())
    return next((k for k, v in ONNX_INPUTS.items() if v == names), None)


def check_onnx_kind(session, path, want: str) -> None:
    """ModelError, in words, when the ONNX file at ``path`` is not the ``want`` network."""
    kind = onnx_kind(session)
    if kind == want:
        return
    what = ONNX_KIND_NAMES.get(kind) or ("a network with inputs "
                                         + ", ".join(i.name for i in session.get_inputs()))
    hint = {"e2e": " (use it with --method e2e or auto, its model.json card beside it)",
            "four-stage": " (pass --method four-stage)"}.get(kind, "") if want != "intrinsic" else ""
    raise ModelError(f"model file {path} holds {what}, not {ONNX_KIND_NAMES[want]}{hint}")


class OnnxSunNet:
    """ONNX Runtime session of an exported SunNet: ``predict((N, 3, S, S) float32) -> (N, 3)``."""

    def __init__(self, path: str | Path | None = None, threads: int = 0):
        self.path = Path(path) if path else DEFAULT_MODEL
        self.session = onnx_session(self.path, threads)
        check_onnx_kind(self.session, self.path, "four-stage")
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


def load_model(path: str | Path | None = None, threads: int = 0) -> OnnxSunNet:
    """The four-stage network of an .onnx file, or the shipped one. Training checkpoints (.pt) load through
    :func:`estimator.checkpoints.load_model`, which needs torch."""
    if path and str(path).endswith(".pt"):
        model_method(path)  # raises the one-line error
    return OnnxSunNet(path, threads)
