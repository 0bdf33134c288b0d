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
# Each method's error per sequence (seq_000000 to seq_000003), degrees, measured at the commits that shipped both
# networks trained with the decoupled sun loss and the fusion calibrated on 96 validation sequences (medians:
# four-stage 56.8, e2e 39.3, fused 21.6). Before them: four-stage 62.9 / 75.3 (median / max), e2e 43.8 / 59.6,
# fused 30.9 / 43.7. Since the e2e network also reads each footage in a mirror (2026-12-19): e2e (24.0, 25.3, 53.3,
# 53.7) -> the values below (median 39.3 -> 34.7), fused (23.4, 19.9, 3.6, 41.2) -> the values below (median
# 21.6 -> 30.0). On seq_000000 the mirrored network's answer moved 5 deg closer to the truth and 16 deg closer to
# the zenith (80 deg high, the truth 62), where the sky's broad vote (83 deg wide) drags the fused answer across
# the zenith: one sequence, one draw; on the 680 validation pieces the fused default stayed 14.1 / 29.5 deg
# cross-validated (14.5 / 29.4 before) while the network alone went from 31.5 / 40.8 to 28.9 / 38.9.
MEASURED = {"four-stage": (80.6, 22.7, 32.9, 104.1), "e2e": (18.8, 8.0, 54.4, 50.6), "fused": (41.9, 18.1, 2.5, 43.3)}
# What the bounds must reject on the same footage: the sun straight overhead is (27.9, 88.0, 52.7, 71.0) deg off,
# the naive rule (the clipped pixels' centroid, else 20 deg up due north) (50.1, 19.6, 0.1, 106.3).
# A margin per sequence: the estimators are deterministic for a seed, so a change beyond it is a change of the
# model or the fusion. The four-stage network alone is weak on this footage (the naive rule beats it on three
# of the four sequences; it wins only on seq_000003, by 2.2 deg), so its margin is tight: a bound loose enough
# to pass the naive rule would accept no information at all.
MARGIN_DEG = {"four-stage": 1.5, "e2e": 10.0, "fused": 10.0}


def _footage():
    for seq in sorted(FOOTAGE.glob("seq_*")):
        truth = np.asarray(json.loads((seq / "poses.json").read_text())["sun_world"])
        yield seq, truth


def _errors(network: str, fused: bool) -> list[float]:
    model = load_e2e_model(None) if network == "e2e" else load_model(None)
    out = []
    for seq, truth in _footage():
        fo = load_footage(seq, seq / "poses.json", work_width=card_work_width(model), warn=lambda m: None)
        res = run_estimate(fo, network, model, fused, seed=0)
        out.append(float(angular_error_deg(res.sun_world, truth)))
    return out


def _within(err, method) -> bool:
    return all(e <= m + MARGIN_DEG[method] for e, m in zip(err, MEASURED[method])) and (
        np.median(err) <= np.median(MEASURED[method]) + MARGIN_DEG[method])


def _baselines() -> dict:
    from estimator.evaluate import naive_rule

    zenith, naive = [], []
    for seq, truth in _footage():
        fo = load_footage(seq, seq / "poses.json", warn=lambda m: None)
        zenith.append(float(angular_error_deg(np.array([0.0, 0.0, 1.0]), truth)))
        naive.append(float(angular_error_deg(naive_rule(fo.frames, fo.poses, fo.hfovs), truth)))
    return {"sun overhead": zenith, "naive rule": naive}


@pytest.mark.parametrize("method", ["four-stage", "e2e", "fused"])
def test_shipped_models_keep_their_accuracy(method):
    assert len(list(FOOTAGE.glob("seq_*"))) == 4
    network, fused = (plan_method("fused")) if method == "fused" else (method, False)
    err = _errors(network, fused)
    assert _within(err, method), err
    for name, base in _baselines().items():  # the bound tells a model from a guess
        assert not _within(base, method), (method, name, base)
