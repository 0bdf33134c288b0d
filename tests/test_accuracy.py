"""Accuracy regression of the shipped models on committed footage (tier 3): four rendered 8-frame sequences
of the validation recipe (seeds 90000 to 90003, outside both the validation and the test split), read as a
user's footage. A model or fusion change that loses accuracy fails here; the thresholds are the figures
measured when the models shipped plus a stated margin (the test only runs the estimators, which are
deterministic for a given seed)."""

import json
from pathlib import Path

import numpy as np
import pytest

from estimator.core.e2e import load_e2e_model
from estimator.core.fusion import plan_method, run_estimate
from estimator.core.geometry import angular_error_deg
from estimator.core.inference import card_work_width, load_model
from estimator.footage import load_footage

pytestmark = pytest.mark.slow  # Blender, training or the add-on: left out of `make test-fast`

FOOTAGE = Path(__file__).with_name("data") / "footage"
MARGIN_DEG = 10.0
# measured at the commits that shipped both networks trained with the decoupled sun loss and the fusion
# calibrated on 96 validation sequences (median, max over the four sequences), degrees. Before them: four-stage
# 62.9 / 75.3, e2e 43.8 / 59.6, fused 30.9 / 43.7; the four-stage network's worst sequence is now worse
# (104.1: an answer that no longer hedges toward the zenith can land on the wrong side of the sky).
MEASURED = {"four-stage": (56.8, 104.1), "e2e": (39.3, 53.7), "fused": (21.6, 41.2)}


def _errors(network: str, fused: bool) -> list[float]:
    model = load_e2e_model(None) if network == "e2e" else load_model(None)
    out = []
    for seq in sorted(FOOTAGE.glob("seq_*")):
        fo = load_footage(
            seq, seq / "poses.json", work_width=card_work_width(model), warn=lambda m: None
        )
        truth = np.asarray(json.loads((seq / "poses.json").read_text())["sun_world"])
        res = run_estimate(fo, network, model, fused, seed=0)
        out.append(float(angular_error_deg(res.sun_world, truth)))
    return out


@pytest.mark.parametrize("method", ["four-stage", "e2e", "fused"])
def test_shipped_models_keep_their_accuracy(method):
    assert len(list(FOOTAGE.glob("seq_*"))) == 4
    network, fused = (plan_method("fused")) if method == "fused" else (method, False)
    err = _errors(network, fused)
    med, worst = MEASURED[method]
    assert np.median(err) <= med + MARGIN_DEG, err
    assert max(err) <= worst + MARGIN_DEG, err
