"""``sunlit train soup``: a uniform weight soup of training runs, i.e. the average of their ``best.pt`` weights,
exported as one model like a run's own (``model.onnx`` + ``model.json``).

Runs fine-tuned from one starting network with the same recipe but other seeds land in the same basin, and
on this project's CPU two such runs differ on the validation footage by as much as the gain over the
starting network (``docs/results.md``); their average costs nothing at inference, unlike an ensemble. The
runs must be of one model (the same ``model_config``, and for the end-to-end model the same parameter
normalisation and token layout); anything else is refused in one line.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from .core.errors import InputError, ModelError
from .outputs import PendingOutputs

# card keys that must agree between the end-to-end runs of a soup (the model's input and output contract)
E2E_CONTRACT = ("model_config", "input_size", "width", "frames", "crops_per_frame", "posenc", "alpha",
                "work_width", "param_stats")


def _load(run: Path) -> dict:
    """The checkpoint of ``run`` (read once: its bytes give both the tensors and the sha256)."""
    import io

    from .training import load_checkpoint

    path = run / "best.pt" if run.is_dir() else run
    if not path.is_file():
        raise InputError(f"{run}: no best.pt (a finished training run folder or its .pt file)")
    raw = path.read_bytes()
    try:
        ck = load_checkpoint(io.BytesIO(raw))
        ck["model"], ck["model_config"]  # noqa: B018  (both must be there)
    except Exception as exc:
        raise ModelError(f"{path}: not a readable training checkpoint ({exc})") from exc
    ck["_path"], ck["_sha256"] = path, hashlib.sha256(raw).hexdigest()
    return ck


def average_state_dicts(states: list[dict]) -> dict:
    """The element-wise mean of floating tensors (weights, BatchNorm statistics); integer buffers (BatchNorm
    batch counts) are taken from the first."""
    import torch

    first = states[0]
    for s in states[1:]:
        if s.keys() != first.keys() or any(s[k].shape != first[k].shape for k in first):
            raise ModelError("soup: the runs' networks have different layers or shapes")
    return {k: (torch.stack([s[k] for s in states]).mean(0) if first[k].is_floating_point() else first[k].clone())
            for k in first}


def make_soup(runs, out_dir, log=print) -> dict:
    """Average ``runs`` (run folders or ``.pt`` files, at least two, of one model) into ``out_dir``; returns the
    card written to ``out_dir/model.json``."""
    runs = [Path(r) for r in runs]
    if len(runs) < 2:
        raise InputError("soup: give at least two training runs")
    cks = [_load(r) for r in runs]
    kind = "e2e" if (cks[0].get("card") or {}).get("kind") == "e2e" else "four-stage"
    for ck in cks[1:]:
        if ck["model_config"] != cks[0]["model_config"]:
            raise ModelError(f"soup: {ck['_path']} is a {ck['model_config']} network, "
                             f"{cks[0]['_path']} a {cks[0]['model_config']} one")
        if kind == "e2e":
            other = [k for k in E2E_CONTRACT if (ck.get("card") or {}).get(k) != cks[0]["card"].get(k)]
            if other:
                raise ModelError(f"soup: {ck['_path']} and {cks[0]['_path']} differ in {', '.join(other)}")
    from .training import save_checkpoint

    state = average_state_dicts([ck["model"] for ck in cks])
    out = Path(out_dir)
    cards = [_run_card(r, ck) for r, ck in zip(runs, cks)]
    members = [{"run": str(r), "sha256": ck["_sha256"], "val_median_deg": c.get("val_median_deg"),
                "seed": (ck.get("train_config") or {}).get("seed")} for r, ck, c in zip(runs, cks, cards)]
    card = dict(cards[0])
    card.pop("val_score", None)
    card.pop("val_median_deg", None)  # the members' early-stopping figures are theirs, not the soup's
    card["soup"] = {"members": members, "rule": "uniform average of the members' best.pt weights"}
    with PendingOutputs() as pending:  # all three files or none
        onnx = pending.stage(out / "model.onnx", "--out")
        if kind == "e2e":
            from .models import build_e2e
            from .train_e2e import export_onnx

            model = build_e2e(cks[0]["model_config"])
            model.load_state_dict(state)
            card["onnx_max_abs_diff"] = export_onnx(model, onnx, card["input_size"], card["width"],
                                                    crops=card["crops_per_frame"])
        else:
            from .checkpoints import export_onnx
            from .models import build_sunnet

            model = build_sunnet(cks[0]["model_config"])
            model.load_state_dict(state)
            export_onnx(model, onnx, model.cfg.input_size)
        keep = {k: cks[0][k] for k in ("model_config", "train_config") if k in cks[0]}  # no optimiser: not resumable
        save_checkpoint(pending.stage(out / "best.pt", "--out"),
                        {**keep, "model": state, **({"card": card} if kind == "e2e" else {})})
        pending.stage(out / "model.json", "--out").write_text(json.dumps(card, indent=2))
        pending.commit()
    log(f"soup of {len(runs)} {kind} runs -> {out / 'model.onnx'} (members' early-stopping medians: "
        + ", ".join(f"{m['val_median_deg']:.2f}" if m["val_median_deg"] is not None else "?" for m in members) + ")")
    return card


def _run_card(run: Path, ck: dict) -> dict:
    path = (run if run.is_dir() else run.parent) / "model.json"
    if path.is_file():
        return json.loads(path.read_text())
    return dict(ck.get("card") or {})

