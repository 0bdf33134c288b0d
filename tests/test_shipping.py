"""What ships and why: the rule that names ``--method auto``'s default from validation figures, what
``--method auto`` reads, the fusion's calibration choice, and ``--record-fusion-card`` proposing cards instead
of rewriting the shipped ones (tier 1: no models run)."""

import json

import numpy as np
import pytest


def _figs(median, mean=None, n=40):
    return {"n": n, "median": median, "mean": median if mean is None else mean}


def test_the_default_is_chosen_on_validation_by_the_written_rule():
    from estimator.core.inference import choose_default_method

    figs = {"four-stage": _figs(30.0, 40.0), "e2e": _figs(32.0, 38.0), "naive rule": _figs(45.0, 50.0),
            "fused (e2e)": _figs(17.0, 29.0), "fused (four-stage)": _figs(16.0, 34.0)}
    assert choose_default_method(figs, "fused (e2e)") == "fused"  # 23.0 against 35.0 and 35.0
    figs["fused (e2e)"] = _figs(36.0, 40.0)  # 38.0
    assert choose_default_method(figs, "fused (e2e)") == "e2e"  # 35.0 ties four-stage's: the first listed wins
    figs["four-stage"] = _figs(29.0, 40.0)
    assert choose_default_method(figs, "fused (e2e)") == "four-stage"  # 34.5: the mean counts, not the median alone
    assert choose_default_method(figs, "fused (four-stage)") == "fused"  # 25.0 with the four-stage network
    worse = {k: v for k, v in figs.items() if not k.startswith("fused")}
    worse["naive rule"] = _figs(20.0, 25.0)
    with pytest.raises(Exception, match="naive rule"):  # nothing beats the naive rule: nothing to ship
        choose_default_method(worse)
    assert choose_default_method({"four-stage": _figs(30.0), "e2e": {"n": 0}}) == "four-stage"  # no figures


def test_the_shipped_card_names_the_default_that_its_validation_figures_choose():
    from estimator.core.fusion import CAMERA_KINDS
    from estimator.core.inference import auto_method, choose_default_method, fusion_card

    card = fusion_card()
    assert card["default_method"] == choose_default_method(card["validation_figures"], card["fused_key"])
    assert auto_method() == card["default_method"]
    assert card["test_split"]["status"] == "spent" and card["test_split"]["seed"] == 104000
    assert set(card["cue_calibration"]) == set(CAMERA_KINDS)  # calibrated per camera kind
    assert set(card["cues"]) == {"visible_sun", "glare", "sky", "cast_shadows"}
    # the cast shadows are trusted as they fare across scene families, not in the validation family alone
    assert card["scene_cue_provenance"]["cues"] == ["cast_shadows"] and card["scene_cue_provenance"]["pieces"] >= 200
    assert all(card["cue_calibration"][k]["cast_shadows"]["n"] > 100 for k in ("static", "moving"))


def test_auto_reads_the_cards_default_and_never_its_test_figures(tmp_path, monkeypatch):
    from estimator.core import inference
    from estimator.core.errors import ModelError

    monkeypatch.setattr(inference, "ASSETS", tmp_path)
    monkeypatch.setattr(inference, "SHIPPED", {"four-stage": tmp_path / "fs.onnx", "e2e": tmp_path / "e2e.onnx"})
    (tmp_path / "fs.onnx").write_bytes(b"x")
    assert inference.auto_method() == "four-stage"  # no fusion card
    card = tmp_path / "fusion.json"
    great = {"four-stage": _figs(50.0), "e2e": _figs(40.0), "fused (e2e)": _figs(5.0)}
    card.write_text(json.dumps({"test_figures": great, "validation_figures": great}))
    assert inference.auto_method() == "four-stage"  # figures alone decide nothing: the card names no default
    card.write_text(json.dumps({"default_method": "fused", "test_figures": {**great, "fused (e2e)": _figs(99.0)}}))
    assert inference.auto_method() == "fused"  # the named default, whatever the test figures say
    card.write_text(json.dumps({"default_method": "e2e"}))
    assert inference.auto_method() == "four-stage"  # a named network that does not ship
    (tmp_path / "e2e.onnx").write_bytes(b"x")
    assert inference.auto_method() == "e2e"
    card.write_text(json.dumps({"default_method": "best"}))
    with pytest.raises(ModelError, match="default_method"):
        inference.auto_method()


def test_recording_proposes_cards_beside_the_report_and_leaves_the_shipped_ones(tmp_path, monkeypatch):
    from estimator import eval_fused
    from estimator.core import inference

    assets = tmp_path / "assets"
    assets.mkdir()
    monkeypatch.setattr(inference, "ASSETS", assets)
    monkeypatch.setattr(inference, "SHIPPED", {"four-stage": assets / "fs.onnx", "e2e": assets / "e2e.onnx"})
    for name in ("fs", "e2e"):
        (assets / f"{name}.onnx").write_bytes(b"x")
        (assets / f"{name}.json").write_text(json.dumps({"name": name}))
    shipped = {"default_method": "four-stage", "network": "e2e"}
    (assets / "fusion.json").write_text(json.dumps(shipped, indent=2))
    before = {p.name: p.read_bytes() for p in assets.iterdir()}
    g = {"all": _figs(30.0)}
    report = {"data": ["val"], "provenance": {"data": [{"path": "val", "seed": 70000, "count": 96}], "sequences": 96},
              "evaluated": "today", "rank_correlation": {"r": 0.5},
              "by_group": {"four-stage": {"all": _figs(30.0, 40.0)}, "e2e": {"all": _figs(32.0, 38.0)},
                           "naive rule": {"all": _figs(45.0, 50.0)}, "fused (e2e)": {"all": _figs(17.0, 29.0)}}}
    out = tmp_path / "report"
    out.mkdir()
    lines = eval_fused.propose_cards(dict(shipped), "validation", report, "fused (e2e)", out)
    assert {p.name: p.read_bytes() for p in assets.iterdir()} == before  # nothing shipped changed
    proposed = json.loads((out / "proposed-fusion.json").read_text())
    assert proposed["default_method"] == "fused"  # the rule, on these validation figures
    assert proposed["validation_provenance"]["data"][0]["seed"] == 70000
    assert json.loads((out / "proposed-e2e.json").read_text())["validation"]["by_group"] == report["by_group"]["e2e"]
    text = "\n".join(lines)
    assert '-  "default_method": "four-stage",' in text and '+  "default_method": "fused",' in text
    assert f"cp {out / 'proposed-fusion.json'} {assets / 'fusion.json'}" in text
    # a test run given the validation run's fusion card keeps that run's network figures in its proposals;
    # without it, a network's proposal starts from the shipped card (here without validation figures)
    test_out = tmp_path / "test-report"
    test_out.mkdir()
    eval_fused.propose_cards(proposed, "test", {**report, "by_group": {"four-stage": g, "e2e": g}}, "fused (e2e)",
                             test_out, out / "proposed-fusion.json")
    e2e_test = json.loads((test_out / "proposed-e2e.json").read_text())
    assert e2e_test["validation"]["by_group"] == report["by_group"]["e2e"] and e2e_test["test"]["by_group"] == g
    eval_fused.propose_cards(proposed, "test", {**report, "by_group": {"e2e": g}}, "fused (e2e)", test_out)
    assert "validation" not in json.loads((test_out / "proposed-e2e.json").read_text())
    test_lines = eval_fused.propose_cards(proposed, "test", {**report, "by_group": {"four-stage": g}}, "fused (e2e)",
                                          tmp_path / "report")
    proposed_test = json.loads((out / "proposed-fusion.json").read_text())
    assert proposed_test["default_method"] == "fused"  # the test split chooses nothing
    assert proposed_test["test_split"]["seed"] == 70000 and proposed_test["test_split"]["status"] == "spent"
    assert [f["seed"] for f in proposed_test["test_split"]["folders"]] == [70000]  # every folder scored is spent
    assert any("test_figures" in line for line in test_lines)


def _sky_and_network_rows(n: int = 60, seed: int = 0) -> list[dict]:
    """Calibration rows: a sky fit that claims 3 deg, 25 deg off on static plates (every other row) and 4 deg
    on moving footage; a network 8 deg off on the plates and 30 deg on moving footage."""
    from types import SimpleNamespace

    from estimator.core.cues import Cue, vmf_loglik
    from estimator.core.four_stage import SequenceResult
    from estimator.core.fusion import cue_poses
    from estimator.core.geometry import camera_pose, sun_vector

    rng = np.random.default_rng(seed)

    def off(v, deg):  # v turned by deg about a random axis
        a = np.cross(v, rng.normal(size=3))
        a /= np.linalg.norm(a)
        t = np.radians(deg)
        return v * np.cos(t) + np.cross(a, v) * np.sin(t) + a * (a @ v) * (1 - np.cos(t))

    rows = []
    for i in range(n):
        static = i % 2 == 0
        truth = sun_vector(rng.uniform(5, 60), rng.uniform(0, 360))
        poses = [np.eye(3)] * 4 if static else [camera_pose(30.0 * k) for k in range(4)]
        sky_sun = off(truth, abs(rng.normal(0, 25 if static else 4)))
        net_sun = off(truth, abs(rng.normal(0, 8 if static else 30)))
        footage = SimpleNamespace(static=static, poses=poses)
        R_f = cue_poses(footage)[1]  # the cues are read in the fusion frame (a static camera: taken level)
        sky = Cue("sky", True, R_f @ sky_sun, 3.0, {}, vmf_loglik(R_f @ sky_sun, 3.0))
        net = SequenceResult(net_sun, 0.0, 0.0, 0.0, [], "e2e")
        rows.append({"footage": footage, "truth": truth, "nets": {"e2e": net, "four-stage": net}, "cues": [sky],
                     "name": f"r{i}", "path": "static" if static else "pan"})
    return rows


def test_the_confidence_map_is_fitted_on_answers_whose_widths_never_saw_them():
    """The pieces of one panorama fall in one fold, and a piece's out-of-fold fusion uses cue widths fitted on
    the other folds only: plates that all come from one panorama have no plates elsewhere to calibrate them,
    so out of fold they are fused with the built-in widths (their sky fit, 25 deg off, believed at 3 deg),
    while in sample the calibration has learnt from their own errors to distrust it."""
    from estimator.eval_fused import _fused_errors, fit_calibration, fold_labels, out_of_fold_fusion

    rows = _sky_and_network_rows()
    for i, r in enumerate(rows):  # the plates are the pieces of one panorama; every moving piece its own
        r["folder"], r["name"] = "data/pano", ("pano_000000/static" if i % 2 == 0 else f"pano_{i:06d}/pan")
    lab = fold_labels(rows, 4)
    assert len(set(lab[::2])) == 1 and len(set(lab)) == 4
    per_fold = [len({r["name"].split("/")[0] for r, j in zip(rows, lab) if j == k}) for k in range(4)]
    assert max(per_fold) - min(per_fold) <= 1  # the sources dealt out evenly
    fused, err = out_of_fold_fusion(rows, "e2e", folds=4)
    assert all(f is not None for f in fused) and np.isfinite(err).all()
    plates = np.arange(0, len(rows), 2)
    cal, _ = fit_calibration(rows)  # in sample: the plates' sky is widened by their own errors
    _, in_sample, _ = _fused_errors(rows, "e2e", None, 1.0, cal)
    _, built_in, _ = _fused_errors([rows[i] for i in plates], "e2e", None, 1.0, {"cues": ["sky"]})
    np.testing.assert_allclose(err[plates], built_in)
    assert np.median(err[plates]) > np.median(in_sample[plates]) + 3.0
    # a cross-fitted map is fitted on the out-of-fold answers: the plates' misses, better-looking in sample,
    # so it states less for them than the map fitted in sample
    crossed, _ = fit_calibration(rows, cross_fit=4)
    assert crossed["cue_calibration"] == cal["cue_calibration"]
    stated = [_fused_errors([rows[i] for i in plates], "e2e", None, 1.0, c)[2].mean() for c in (cal, crossed)]
    assert stated[1] < stated[0] - 0.2


def test_the_calibration_report_gives_its_own_cross_validated_figures(tmp_path):
    """``--calibrate``'s report (from the pieces' readings) gives, beside its in-sample figures, the figures
    of its own procedure on pieces it did not see: each fold fused and stated by a calibration of the
    others."""
    from estimator.core.geometry import sun_vector
    from estimator.eval_fused import fused_report

    rows = _sky_and_network_rows()
    for i, r in enumerate(rows):
        r.update(folder=str(tmp_path / "pano"), name=f"pano_{i // 2:06d}/{r['path']}", elevation=30.0,
                 static=r["footage"].static, sun_in_view=False, naive=sun_vector(90.0, 0.0),
                 time={"cues_s": 0.0})
    (tmp_path / "pano").mkdir()
    report = fused_report(rows, [tmp_path / "pano"], tmp_path / "out", 0, True, None, None, {}, None, ["pan"])
    cv = report["cross_validated"]
    assert cv["folds"] == 4 and set(cv["by_kind"]) == {"all", "static", "pan"}
    assert 0.0 < cv["by_kind"]["all"]["brier"] < 0.25 and cv["by_kind"]["all"]["n"] == len(rows)
    in_sample = report["by_group"]["fused (e2e)"]["all"]["median"]
    assert cv["median_deg"] >= in_sample - 1.0  # no better than in sample
    assert "cross-validated (4 folds" in report["text"] and (tmp_path / "out" / "report.txt").exists()


def test_the_calibration_is_fitted_per_camera_kind_and_the_split_rules_hold():
    """A sky fit that claims 3 deg: on static plates it was 25 deg off, on moving footage 4 deg. The fitted
    calibration widens it on static plates only; the fused answer of a static plate then follows the network,
    which was 8 deg off there; the confidence's map is fitted per kind."""
    from estimator.core.fusion import camera_kind
    from estimator.core.geometry import angular_error_deg
    from estimator.eval_fused import _fused_errors, check_record_arguments, fit_calibration

    rows = _sky_and_network_rows()
    assert camera_kind(rows[0]["footage"]) == "static" and camera_kind(rows[1]["footage"]) == "moving"
    cal, scores = fit_calibration(rows)
    assert cal["cue_calibration"]["static"]["sky"]["sigma_deg"] >= 15.0
    assert cal["cue_calibration"]["moving"]["sky"]["sigma_deg"] <= 6.0
    assert cal["cue_calibration"]["static"]["network:e2e"]["sigma_deg"] <= 12.0
    assert {c["network"] for c in scores} == {"e2e", "four-stage"} and cal["network"] == "e2e"
    maps = cal["confidence_calibration"]
    assert "all" in maps and maps["all"]["n"] == 60  # pooled; the kinds have fewer than MIN_MAP_ANSWERS each
    assert set(maps) == {"all"} and set(maps["all"]["w"]) >= {"log_odds", "network_gap", "sky"}
    fused, err, _ = _fused_errors(rows, "e2e", None, 1.0, cal)
    _, raw, _ = _fused_errors(rows, "e2e", 20.0, 1.0, None)
    st = np.array([r["footage"].static for r in rows])
    assert np.median(err[st]) < np.median(raw[st])  # the static plates follow the better network
    assert np.median(err[~st]) <= np.median(raw[~st]) + 1.0  # moving footage keeps its sky
    assert all(f.camera_kind == ("static" if s else "moving") for f, s in zip(fused, st))
    assert float(angular_error_deg(fused[1].sun_world, rows[1]["truth"])) < 20.0
    with pytest.raises(Exception, match="calibrate"):
        check_record_arguments(calibrate=False, record="validation")
    with pytest.raises(Exception, match="never chosen on"):
        check_record_arguments(calibrate=True, record="test")


def test_a_report_names_its_footage_by_recipe_seeds_and_count(tmp_path):
    from estimator.config import dump_yaml
    from estimator.eval_fused import data_provenance

    d = tmp_path / "test-seq-82000"
    d.mkdir()
    (d / "dataset.yaml").write_text(dump_yaml({"sunlit_version": "0.1.0", "seed": 82000, "count": 40, "kind": "sequence",
                                               "recipe": "estimator/recipes/val-sequences.yaml", "config": {"a": 1}}))
    (got,) = data_provenance([d])
    assert (got["recipe"], got["seed"], got["count"]) == ("estimator/recipes/val-sequences.yaml", 82000, 40)
    assert len(got["config_sha256"]) == 64
    (bare,) = data_provenance([tmp_path / "no-record"])
    assert bare == {"path": str(tmp_path / "no-record")}
