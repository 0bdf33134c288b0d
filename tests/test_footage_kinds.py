"""Footage shaped like what users bring (pans, locked-off plates) cut from panoramas, and the fusion's
calibration per camera kind: cue widths and outlier rates by maximum likelihood, and a confidence that means
what it says."""

import numpy as np
import pytest

from estimator.core.geometry import angular_error_deg, camera_yaw_deg, sun_vector
from estimator.panoseq import path_poses, sun_in_frame


@pytest.mark.parametrize("kind", ["pan", "static"])
@pytest.mark.parametrize("want", [True, False])
def test_pans_and_plates_see_the_sun_as_asked(kind, want):
    for seed in range(20):
        rng = np.random.default_rng(seed)
        sun = sun_vector(rng.uniform(3, 60), rng.uniform(0, 360))
        poses, seen = path_poses(kind, rng, 8, 65.0, 4 / 3, sun, sun_in_view=want)
        assert seen == want == any(sun_in_frame(R, sun, 65.0, 4 / 3) for R in poses)
        yaws = np.unwrap(np.radians([camera_yaw_deg(R) for R in poses]))
        if kind == "static":
            assert all(np.array_equal(R, poses[0]) for R in poses)
        else:  # one continuous pan in order, 50-100 deg, evenly stepped
            span = np.degrees(yaws[-1] - yaws[0])
            steps = np.degrees(np.diff(yaws))
            assert 40 <= span <= 110 and np.all(steps > 0) and steps.max() < 2 * steps.min() + 1e-9


def test_sun_in_frame_projects_through_the_camera():
    from estimator.core.geometry import camera_pose

    R = camera_pose(90.0, 0.0, 0.0)  # looking east
    assert sun_in_frame(R, sun_vector(5.0, 90.0), 60.0, 4 / 3)
    assert not sun_in_frame(R, sun_vector(5.0, 135.0), 60.0, 4 / 3)  # 45 deg right of a 30 deg half-width
    assert not sun_in_frame(R, sun_vector(5.0, 270.0), 60.0, 4 / 3)  # behind
    assert not sun_in_frame(R, sun_vector(40.0, 90.0), 60.0, 4 / 3)  # above a 23 deg half-height


def test_the_mixture_fit_recovers_a_width_and_an_outlier_rate():
    from estimator.eval_fused import fit_mixture

    rng = np.random.default_rng(0)
    n, sigma, eps = 400, 10.0, 0.3
    v = rng.normal(0, np.radians(sigma), (n, 2))  # a small-angle von Mises-Fisher spread
    err = np.degrees(np.hypot(v[:, 0], v[:, 1]))
    out = rng.random(n) < eps
    err[out] = np.degrees(np.arccos(rng.uniform(-1, 1, out.sum())))  # uniform over the sphere
    fit = fit_mixture(err, np.zeros(n))
    assert 8.0 <= fit["sigma_deg"] <= 12.0 and 0.2 <= fit["outlier"] <= 0.4
    # a cue whose own width is already wider than its errors keeps its own width: the floor stays low
    assert fit_mixture(err[~out], np.full((~out).sum(), 30.0))["sigma_deg"] <= 10.0


def _cue(name, sun, sigma):
    from estimator.core.cues import Cue, vmf_loglik

    return Cue(name, True, sun, sigma, {}, vmf_loglik(sun, sigma))


def test_a_calibrated_cue_is_widened_and_wrong_as_often_as_on_validation():
    from estimator.core.fusion import calibrate_cue, fuse, network_cue

    sky = _cue("sky", sun_vector(20.0, 100.0), 3.0)
    cal = {"sky": {"sigma_deg": 25.0, "outlier": 0.5}, "network:e2e": {"sigma_deg": 12.0, "outlier": 0.05}}
    wide = calibrate_cue(sky, cal)
    assert wide.sigma_deg == pytest.approx(25.0) and wide.detail["outlier"] == 0.5
    assert wide.detail["own_sigma_deg"] == 3.0
    d = np.array([sun_vector(20.0, 110.0)])
    assert wide.loglik(d)[0] == pytest.approx(sky.loglik(d)[0] * (3.0 / 25.0) ** 2)  # tempered, same shape
    net = network_cue(sun_vector(30.0, 160.0), "e2e", 30.0)
    assert calibrate_cue(net, cal).sigma_deg == 12.0  # a network's width is the calibrated one
    assert calibrate_cue(_cue("shadow", sky.sun_world, 1.0), {"shadow": {"sigma_deg": 50.0}}).sigma_deg == 1.0
    # a sky fit sure of itself outvotes the network; calibrated as it did on validation, it no longer does
    raw = fuse([net, sky])
    cal_f = fuse([net, sky], calibration=cal)
    assert angular_error_deg(raw.sun_world, sky.sun_world) < 2.0
    assert angular_error_deg(cal_f.sun_world, net.sun_world) < angular_error_deg(cal_f.sun_world, sky.sun_world)
    assert [c.sigma_deg for c in cal_f.cues] == [12.0, pytest.approx(25.0)] and sky.sigma_deg == 3.0


def test_the_confidence_map_is_logistic_in_its_features():
    from estimator.core.cues import Cue, vmf_loglik
    from estimator.core.fusion import confidence_features, map_confidence

    assert map_confidence(0.7, None) == 0.7
    assert map_confidence(0.7, {"b": 0.0, "w": {"log_odds": 1.0}}) == pytest.approx(0.7)
    net = Cue("network", True, sun_vector(10.0, 0.0), 20.0, {}, vmf_loglik(sun_vector(10.0, 0.0), 20.0))
    sky = Cue("sky", True, sun_vector(40.0, 0.0), 5.0, {}, vmf_loglik(sun_vector(40.0, 0.0), 5.0))
    f = confidence_features(0.9, 10.0, sun_vector(40.0, 0.0), [net, sky])
    assert f["log_odds"] == pytest.approx(np.log(9.0)) and f["log_rms"] == pytest.approx(0.0)
    assert f["sky"] == 1.0 and f["visible_sun"] == 0.0 and f["network_gap"] == pytest.approx(1.0)
    assert f["sky_gap"] == pytest.approx(0.0, abs=1e-6) and f["glare_gap"] == 0.0  # the sky is the answer; no glare
    glare = Cue("glare", True, sun_vector(40.0, 60.0), 15.0, {}, vmf_loglik(sun_vector(40.0, 60.0), 15.0))
    cast = Cue("cast_shadows", True, None, 8.0, {"axial": True, "axis_azimuth_deg": 160.0}, lambda d: 0 * d[:, 0])
    g = confidence_features(0.9, 10.0, sun_vector(40.0, 0.0), [net, sky, glare, cast])
    # the glare 60 deg of azimuth away at 40 deg elevation: 2 asin(cos 40 sin 30) = 45.0 deg from the answer
    assert g["glare_gap"] == pytest.approx(2 * np.degrees(np.arcsin(np.cos(np.radians(40)) * 0.5)) / 30.0)
    assert g["cast_shadows_gap"] == pytest.approx(20.0 / 30.0)  # an axis: 160 deg is 20 deg from 0 (via 180)
    assert g["cast_shadows"] == 1.0 and g["sky_gap"] == pytest.approx(0.0, abs=1e-6)
    cmap = {"b": -1.0, "w": {"log_odds": 0.5, "network_gap": -2.0, "sky": 0.3}}
    z = -1.0 + 0.5 * np.log(9.0) - 2.0 + 0.3
    assert map_confidence(0.9, cmap, f) == pytest.approx(1 / (1 + np.exp(-z)))


def test_calibration_figures_score_a_confidence_that_lies_and_one_that_does_not():
    from estimator.eval_fused import calibration_figures

    rng = np.random.default_rng(1)
    conf = rng.uniform(0, 1, 2000)
    honest_err = np.where(rng.random(2000) < conf, 5.0, 40.0)  # hits as often as it says
    good = calibration_figures(honest_err, conf)
    sure_and_wrong = calibration_figures(np.full(2000, 40.0), np.full(2000, 0.95))
    assert good["brier"] < 0.2 and abs(good["hit_rate"] - good["mean_confidence"]) < 0.03
    assert all(abs(b["hit_rate"] - b["confidence"]) < 0.06 for b in good["curve"])
    assert sure_and_wrong["brier"] == pytest.approx(0.9025) and sure_and_wrong["sure_within"] == 0.0


def test_the_report_splits_a_validation_pool_by_folder():
    from estimator.eval_fused import by_folder

    rows = [{"folder": "data/val-pano"}] * 4 + [{"folder": "data/val-village"}] * 2
    errs = {"fused (e2e)": np.array([1.0, 2.0, 3.0, 40.0, 50.0, 70.0]), "e2e": np.arange(6.0),
            "naive rule": np.full(6, 90.0)}
    out = by_folder(rows, errs, {"key": "fused (e2e)", "confidence": np.array([1, 1, 1, 0, 1, 0.5])})
    assert list(out) == ["val-pano", "val-village"]
    assert out["val-pano"]["n"] == 4 and out["val-pano"]["median"] == 2.5 and out["val-pano"]["brier"] == 0.0
    assert out["val-village"]["e2e_median"] == 4.5 and out["val-village"]["brier"] == (1 + 0.25) / 2
    clash = by_folder([{"folder": "a/val-pano"}] * 4 + [{"folder": "b/val-pano"}] * 2, errs,
                      {"key": "fused (e2e)", "confidence": np.ones(6)})
    assert {k: v["n"] for k, v in clash.items()} == {"a/val-pano": 4, "b/val-pano": 2}


def test_camera_kinds_by_how_much_sky_the_footage_sweeps():
    from types import SimpleNamespace

    from estimator.core.fusion import camera_kind, view_arc_deg
    from estimator.core.geometry import camera_pose

    plate = SimpleNamespace(static=True, poses=[np.eye(3)] * 8)
    walk = SimpleNamespace(static=False, poses=[camera_pose(100 + 3 * k, 2.0) for k in range(8)])
    pan = SimpleNamespace(static=False, poses=[camera_pose(100 + 10 * k, 2.0) for k in range(8)])
    assert view_arc_deg(walk.poses) == pytest.approx(21.0, abs=0.1)
    turn = SimpleNamespace(static=False, poses=[camera_pose(100 + 45 * k, 2.0) for k in range(8)])
    assert [camera_kind(f) for f in (plate, walk, pan, turn)] == ["static", "narrow", "moving", "wide"]
    # a posed camera that never turns sees one view of the sky, as a plate does
    assert camera_kind(SimpleNamespace(static=False, poses=[camera_pose(40.0)] * 8)) == "static"
