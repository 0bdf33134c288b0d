"""The cast-shadows cue (tier 1): long shadows drawn on a level ground through a posed camera give the axis
of the sun's azimuth, a ground without shadows says nothing, its likelihood reads the azimuth alone, its
calibration recovers a known width, and the fusion reads it only where its card names it."""

import numpy as np
import pytest

from estimator.core.cast_shadows import MIN_EDGES, axial_error_deg, axial_loglik, cast_shadow_cue
from estimator.core.cues import Cue, frame_directions
from estimator.core.errors import ModelError
from estimator.core.fusion import FUSED_CUES, card_cues, fuse, network_cue, physical_cues
from estimator.core.geometry import camera_pose, sun_vector

LIT = np.array([0.55, 0.45, 0.30])  # warm sunlit ground (linear)
SHADE = np.array([0.06, 0.07, 0.10])  # the same ground lit by the sky alone: darker and bluer


def _ground_frame(yaw_deg, shadow_az_deg, shape=(240, 320), hfov=60.0, pitch=-35.0, stripes=True, seed=0):
    """An 8-bit frame of a level ground one unit below the camera, with long shadow stripes along
    ``shadow_az_deg`` (as poles cast them) and a sky above the horizon; its pose."""
    rng = np.random.default_rng(seed)
    R = camera_pose(yaw_deg, pitch, 0.0)
    d = frame_directions(shape, hfov, R)
    img = np.empty(shape + (3,))
    img[...] = [0.3, 0.5, 0.9]  # sky
    ground = d[..., 2] < -0.02
    X = d[ground] / -d[ground][:, 2:3]
    a = np.array([np.sin(np.radians(shadow_az_deg)), np.cos(np.radians(shadow_az_deg))])
    across = X[:, 0] * a[1] - X[:, 1] * a[0]
    shade = np.zeros(len(X), bool)
    if stripes:
        for c in np.arange(-12.0, 12.0, 1.6):  # stripes 0.5 wide, 1.6 apart
            shade |= np.abs(across - c) < 0.25
    g = np.where(shade[:, None], SHADE, LIT) * rng.uniform(0.9, 1.1, (len(X), 1))
    img[ground] = g
    srgb = np.where(img <= 0.0031308, 12.92 * img, 1.055 * np.clip(img, 0, None) ** (1 / 2.4) - 0.055)
    return np.clip(np.round(255 * srgb), 0, 255).astype(np.uint8), R


@pytest.mark.parametrize("shadow_az", [20.0, 75.0, 140.0])
def test_long_shadows_give_the_azimuth_axis(shadow_az):
    frames, poses = zip(*[_ground_frame(yaw, shadow_az, seed=k) for k, yaw in enumerate((0.0, 40.0, 80.0))])
    c = cast_shadow_cue(list(frames), list(poses), [60.0] * 3)
    assert c.fired and c.sun_world is None and c.detail["edges"] >= MIN_EDGES
    sun = sun_vector(20.0, shadow_az + 180.0)  # the sun stands opposite its shadows
    assert axial_error_deg(c.detail["axis_azimuth_deg"], sun) < 3.0
    assert c.detail["resultant"] > 0.5 and c.sigma_deg < 10.0


def test_a_ground_without_shadows_says_nothing():
    f, R = _ground_frame(0.0, 30.0, stripes=False)
    c = cast_shadow_cue([f], [R], [60.0])
    assert not c.fired and "shadow" in c.detail["reason"]


def test_the_likelihood_reads_the_azimuth_axis_alone():
    ll = axial_loglik(np.radians(30.0), 10.0)
    v = ll(np.array([sun_vector(20, az) for az in (30, 210, 120, 300)]))
    assert v[0] == pytest.approx(v[1]) and v[0] > 0 > v[2]  # either end of the axis; not across it
    assert v[2] == pytest.approx(v[3])
    # a ratio to a uniform azimuth at every elevation (a density of the azimuth given it), and a higher sun's
    # shorter shadows say less
    az = np.linspace(0, 360, 3600, endpoint=False)
    for el in (5.0, 30.0, 60.0, 85.0):
        assert np.mean(np.exp(ll(np.array([sun_vector(el, a) for a in az])))) == pytest.approx(1.0, rel=1e-3)
    on_axis = ll(np.array([sun_vector(el, 30.0) for el in (5.0, 30.0, 60.0)]))
    assert on_axis[0] > on_axis[1] > on_axis[2] > 0


def test_axial_error_folds_to_ninety_degrees():
    assert axial_error_deg(10.0, sun_vector(0.0, 190.0)) == pytest.approx(0.0, abs=1e-9)
    assert axial_error_deg(10.0, sun_vector(0.0, 100.0)) == pytest.approx(90.0, abs=1e-9)
    assert axial_error_deg(170.0, sun_vector(30.0, 5.0)) == pytest.approx(15.0, abs=1e-9)


def test_the_axial_calibration_recovers_a_known_width():
    from estimator.eval_fused import fit_axial_mixture

    rng = np.random.default_rng(3)
    e = np.abs(rng.normal(0.0, 8.0, 400))
    e = np.where(rng.random(400) < 0.2, rng.uniform(0, 90, 400), e)  # a fifth are outliers
    fit = fit_axial_mixture(np.minimum(e, 90.0), np.full(400, 1.0))
    assert fit["sigma_deg"] in (6.0, 8.0, 10.0) and 0.1 <= fit["outlier"] <= 0.3


def test_the_fusion_takes_the_axis_and_leaves_the_side_to_the_other_cues():
    axis = Cue("cast_shadows", True, None, 5.0, {"axial": True, "axis_azimuth_deg": 60.0},
               axial_loglik(np.radians(60.0), 5.0))
    net = network_cue(sun_vector(30.0, 225.0), "e2e", 30.0)  # 15 deg off the axis's far end (240)
    f = fuse([net, axis])
    assert axial_error_deg(60.0, f.sun_world) < 3.0
    el = np.degrees(np.arcsin(f.sun_world[2]))
    assert f.sun_world @ sun_vector(el, 240.0) > np.cos(np.radians(3.0))  # the network's end of the axis
    assert 20.0 < el <= 30.0  # its elevation, a little lower: a sharp axis is likelier under a low sun
    assert any("no physical cue" in r for r in f.reasons)  # the elevation is the network's alone
    sky = Cue("sky", True, sun_vector(20.0, 150.0), 3.0, {}, None)  # a sky whose azimuth is across the axis
    from estimator.core.cues import vmf_loglik

    sky.loglik = vmf_loglik(sky.sun_world, 3.0)
    assert any("off the cast_shadows cue's axis" in r for r in fuse([net, axis, sky]).reasons)


def test_the_card_names_the_cues_the_fusion_reads(monkeypatch):
    from estimator.core import inference
    from estimator.core.fusion import fusion_settings
    from estimator.footage import Footage

    f, R = _ground_frame(0.0, 30.0)
    fo = Footage(frames=[f], names=["a"], poses=[R], hfovs=[60.0], static=False)
    assert "cast_shadows" not in fusion_settings()["cues"]  # the shipped card evaluates it, does not fuse it
    assert [c.name for c in physical_cues(fo)] == list(FUSED_CUES)
    monkeypatch.setattr(inference, "fusion_card", lambda: {"cues": ["sky", "cast_shadows"]})
    assert [c.name for c in physical_cues(fo, names=fusion_settings()["cues"])] == ["sky", "cast_shadows"]
    assert card_cues({}) == FUSED_CUES and card_cues({"cues": []}) == ()  # none named: the network alone
    for bad in ("sky", ["sky", "shadows"], None):
        with pytest.raises(ModelError, match="fusion card's cues"):
            card_cues({"cues": bad})
