"""Fine-tuning: torch weights rebuilt from exported ONNX networks (the shipped models exist only as ONNX, with
BatchNorm folded away), BatchNorm statistics recalibrated without changing the function, and both trainers'
``init_from`` starting exactly where the source network stands."""

from dataclasses import replace

import numpy as np
import pytest
import torch
from synthetic import pano_dataset

from estimator.core.errors import ModelError
from estimator.models import build_e2e, build_sunnet
from estimator.models.from_onnx import calibrate_batchnorm, load_onnx_weights

ASSETS = "estimator/assets"


@pytest.fixture(scope="module")
def rebuilt_sunnet():
    """The shipped four-stage network rebuilt in torch from its ONNX file (once for the tests below), and the
    rebuild's own check."""
    torch.manual_seed(0)
    model = build_sunnet("compact")
    x = torch.rand(6, 3, 64, 64)
    return model, load_onnx_weights(model, f"{ASSETS}/sunnet-compact.onnx", (x,))


def test_the_shipped_four_stage_network_comes_back_to_torch_exactly(rebuilt_sunnet):
    model, check = rebuilt_sunnet
    assert check["max_abs_diff"] < 1e-5
    # a different input than the check used gives the ONNX model's answer too
    import onnxruntime as ort

    y = torch.rand(3, 3, 64, 64)
    ref = ort.InferenceSession(f"{ASSETS}/sunnet-compact.onnx", providers=["CPUExecutionProvider"])
    want = ref.run(None, {ref.get_inputs()[0].name: y.numpy()})[0]
    with torch.no_grad():
        assert np.abs(model.eval()(y).numpy() - want).max() < 1e-5


def test_the_shipped_e2e_model_comes_back_to_torch_exactly():
    torch.manual_seed(0)
    model = build_e2e("compact")
    crops, pe = torch.rand(1, 12, 3, 64, 64), torch.rand(1, 12, 192)
    assert load_onnx_weights(model, f"{ASSETS}/e2e-compact.onnx", (crops, pe))["max_abs_diff"] < 1e-5


def test_batchnorm_calibration_keeps_the_function_and_makes_training_mode_agree(rebuilt_sunnet):
    import copy

    torch.manual_seed(1)
    model = copy.deepcopy(rebuilt_sunnet[0]).eval()
    x = torch.rand(24, 3, 64, 64)

    with torch.no_grad():
        before = model(x)
        uncalibrated = copy.deepcopy(model).train()(x)  # batch statistics the folded weights never saw
    assert calibrate_batchnorm(model, [(x,)]) == sum(isinstance(m, torch.nn.BatchNorm2d) for m in model.modules())
    with torch.no_grad():
        after = model(x)
        model.train()
        trained_mode = model(x)  # on the calibration batch itself: batch statistics = running statistics
    assert (after - before).abs().max() < 1e-4
    assert (trained_mode - before).abs().max() < 1e-2 * before.abs().max()
    assert (uncalibrated - before).abs().max() > 10 * (trained_mode - before).abs().max()


def test_a_network_of_another_config_is_refused_in_one_line():
    model = build_sunnet("tiny")
    with pytest.raises(ModelError, match="folded convolutions|shape") as err:
        load_onnx_weights(model, f"{ASSETS}/sunnet-compact.onnx", (torch.rand(2, 3, 32, 32),))
    assert "\n" not in str(err.value)


@pytest.fixture(scope="module")
def panos(tmp_path_factory):
    return pano_dataset(tmp_path_factory.mktemp("ft-panos") / "ds", 12)


def _quiet(lines):
    return lambda m: lines.append(m)


@pytest.mark.slow
def test_single_fine_tuning_starts_from_the_exported_network(panos, tmp_path):
    from estimator.train_single import load_train_config, train

    cfg = replace(load_train_config(preset="tiny"), epochs=2, steps_per_epoch=4, lr=3e-3)
    base = train(cfg, [panos], tmp_path / "base", progress=False, log=lambda m: None)
    for source in ("model.onnx", "best.pt"):
        lines = []
        card = train(replace(cfg, epochs=1, init_from=str(tmp_path / "base" / source)), [panos],
                     tmp_path / f"ft-{source}", progress=False, log=_quiet(lines))
        start = card["init_from"]["val_median_deg"]
        # the same validation split, the same network: the base run's best score, to float precision
        assert start == pytest.approx(base["val_median_deg"], abs=1e-3), source
        assert any(line.startswith("before training: validation") for line in lines)
        assert len(card["init_from"]["sha256"]) == 64
    with pytest.raises(ModelError, match="holds e2e-compact"):
        train(replace(cfg, init_from=f"{ASSETS}/e2e-compact.onnx"), [panos], tmp_path / "wrong", progress=False,
              log=lambda m: None)


@pytest.mark.slow
def test_e2e_fine_tuning_keeps_the_source_parameter_normalisation(panos, tmp_path):
    from estimator.train_e2e import load_train_config, train

    cfg = replace(load_train_config(preset="tiny"), epochs=1, steps_per_epoch=3)
    base = train(cfg, [panos], tmp_path / "base", progress=False, log=lambda m: None)
    half = pano_dataset(tmp_path / "other", 13, width=96)  # one more sky: a codec fitted to it would differ
    card = train(replace(cfg, init_from=str(tmp_path / "base" / "model.onnx")), [half], tmp_path / "ft",
                 progress=False, log=lambda m: None)
    assert card["param_stats"] == base["param_stats"]
    assert card["init_from"]["onnx_max_abs_diff"] < 1e-4
    assert np.isfinite(card["init_from"]["val_median_deg"])
    with pytest.raises(Exception, match="init_backbone and init_from"):
        train(replace(cfg, init_from=str(tmp_path / "base" / "best.pt"), init_backbone="x.pt"), [panos],
              tmp_path / "both", progress=False, log=lambda m: None)
