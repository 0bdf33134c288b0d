"""The sun from a shadow's three clicks (estimator/core/shadow.py): exact recovery, refusals, the propagated
uncertainty against Monte Carlo, several shadows, the fusion with cues that disagree, and the CLI on a
rendered plate."""

import json
import subprocess
import sys

import numpy as np
import pytest

from datagen.shadow_plate import sample_plate
from estimator.core.cues import Cue, vmf_loglik
from estimator.core.errors import InputError
from estimator.core.fusion import fuse, network_cue
from estimator.core.geometry import angular_error_deg, camera_pose, sun_vector
from estimator.core.shadow import (
    ShadowClicks,
    combine_shadows,
    frame_index,
    parse_shadow_spec,
    project_point,
    shadow_cue,
    sun_from_shadow,
)

SIZE, HFOV = (320, 240), 60.0


def clicks_of(plate, noise_px=0.0, rng=None):
    pts = [np.asarray(p) for p in (plate.base_px, plate.top_px, plate.tip_px)]
    if noise_px:
        pts = [p + rng.normal(0, noise_px, 2) for p in pts]
    return ShadowClicks(*(tuple(p) for p in pts), plate.size, plate.hfov_deg)


def test_exact_clicks_recover_the_sun_whatever_the_geometry():
    rng = np.random.default_rng(0)
    for _ in range(100):
        plate = sample_plate(rng, SIZE, HFOV)
        res = sun_from_shadow(plate.R_world_from_camera, clicks_of(plate))
        assert angular_error_deg(res.sun_world, plate.sun_world) < 1e-6
        assert res.elevation_deg == pytest.approx(plate.sun_elevation_deg, abs=1e-6)
        # the object's height over the camera's: the scale that cancels
        assert res.height_ratio == pytest.approx(plate.pole_height_m / plate.camera_height_m, rel=1e-6)


def test_the_camera_height_cancels():
    """The same view of a scene twice as large (pole, distances and camera height doubled) gives the same
    pixels, hence the same sun: nothing about the scale is needed."""
    R = camera_pose(30.0, -10.0)
    s = sun_vector(40.0, 250.0)
    for scale in (1.0, 2.0, 7.5):
        cam = np.array([0, 0, 1.6]) * scale
        base = np.array([3.0, 7.0, 0.0]) * scale
        tip = base - np.r_[s[:2] / np.linalg.norm(s[:2]), 0] * 2.0 * scale / np.tan(np.radians(40.0))
        px = [project_point(R, p - cam, SIZE, HFOV) for p in (base, base + [0, 0, 2.0 * scale], tip)]
        res = sun_from_shadow(R, ShadowClicks(*map(tuple, px), SIZE, HFOV))
        assert angular_error_deg(res.sun_world, s) < 1e-6


def test_impossible_geometry_is_refused_in_words():
    plate = sample_plate(np.random.default_rng(1), SIZE, HFOV)
    R = plate.R_world_from_camera
    b, t, s = plate.base_px, plate.top_px, plate.tip_px
    horizon_y = project_point(R, np.array([np.sin(np.radians(plate.camera_yaw_deg)),
                                           np.cos(np.radians(plate.camera_yaw_deg)), 0.0]) * 1e4, SIZE, HFOV)[1]
    sky_point = (s[0], max(horizon_y - 5, 1.0))
    with pytest.raises(InputError, match="tip: the point lies on or above the horizon"):
        sun_from_shadow(R, ShadowClicks(b, t, sky_point, SIZE, HFOV))
    with pytest.raises(InputError, match="base and the tip are the same point"):
        sun_from_shadow(R, ShadowClicks(b, t, (b[0] + 0.5, b[1]), SIZE, HFOV))
    below = (b[0], b[1] + 30)  # the "top" clicked under the foot
    with pytest.raises(InputError, match="top lies below the base"):
        sun_from_shadow(R, ShadowClicks(b, below, s, SIZE, HFOV))
    with pytest.raises(InputError, match="outside the 320x240 frame"):
        sun_from_shadow(R, ShadowClicks(b, t, (400.0, 10.0), SIZE, HFOV))


def test_propagated_uncertainty_matches_monte_carlo():
    """3 px of click noise: the predicted per-axis width against the spread of 120 noisy re-clicks per plate."""
    rng = np.random.default_rng(2)
    ratios = []
    for _ in range(5):
        plate = sample_plate(rng, SIZE, HFOV)
        pred = sun_from_shadow(plate.R_world_from_camera, clicks_of(plate), click_px=3.0, floor_deg=0.0)
        errs = []
        for _ in range(120):
            try:
                r = sun_from_shadow(plate.R_world_from_camera, clicks_of(plate, 3.0, rng), floor_deg=0.0)
            except InputError:
                continue
            errs.append(float(angular_error_deg(r.sun_world, plate.sun_world)))
        rms_axis = np.sqrt(np.mean(np.square(errs)) / 2)  # an isotropic 2-D error: rms = sqrt(2) sigma
        ratios.append(rms_axis / pred.sigma_deg)
    assert 0.6 < np.median(ratios) < 1.6, ratios


def test_several_shadows_combine_and_a_disagreeing_one_is_named():
    rng = np.random.default_rng(3)
    plate = sample_plate(rng, SIZE, HFOV)
    R = plate.R_world_from_camera
    a = sun_from_shadow(R, clicks_of(plate, 1.0, rng), click_px=1.0)
    b = sun_from_shadow(R, clicks_of(plate, 1.0, rng), click_px=1.0)
    sun, sigma, notes = combine_shadows([a, b])
    assert sigma < min(a.sigma_deg, b.sigma_deg)
    assert angular_error_deg(sun, a.sun_world) <= angular_error_deg(a.sun_world, b.sun_world) + 1e-9
    assert not notes
    other = sample_plate(np.random.default_rng(99), SIZE, HFOV)  # a shadow of another sun
    c = sun_from_shadow(other.R_world_from_camera, clicks_of(other), click_px=1.0)
    assert angular_error_deg(c.sun_world, a.sun_world) > 20
    _, _, notes = combine_shadows([a, c])
    assert notes and notes[0].startswith("shadows 1 and 2 disagree")


def test_the_shadow_outvotes_a_disagreeing_network_and_sky_and_the_disagreement_is_reported():
    plate = sample_plate(np.random.default_rng(4), SIZE, HFOV)
    shadow = shadow_cue([sun_from_shadow(plate.R_world_from_camera, clicks_of(plate))])
    truth = plate.sun_world
    wrong = sun_vector(plate.sun_elevation_deg + 25, plate.sun_azimuth_deg + 60)
    sky_wrong = sun_vector(max(plate.sun_elevation_deg - 10, 2), plate.sun_azimuth_deg - 70)
    net = network_cue(wrong, "e2e", 20.0)
    sky = Cue("sky", True, sky_wrong, 4.0, {}, vmf_loglik(sky_wrong, 4.0))
    fused = fuse([net, sky, shadow])
    assert angular_error_deg(fused.sun_world, truth) < 1.5
    assert any("shadow" in r and "disagree" in r for r in fused.reasons)
    assert fused.cues[-1].weight > 0.5
    # without the shadow the same cues answer far from the truth: the shadow is what moved it
    assert angular_error_deg(fuse([net, sky]).sun_world, truth) > 20


def test_shadow_specs_and_frames():
    spec = parse_shadow_spec("shots/a:b/frame_01.png:10,200:12.5,80:150,210")
    assert spec.frame == "shots/a:b/frame_01.png" and spec.top == (12.5, 80.0)
    for bad in ("frame.png:10,20:30,40", "frame.png:10:20,30:40,50", ":1,2:3,4:5,6", "f:1,x:3,4:5,6",
                "f:1,nan:3,4:5,6"):
        with pytest.raises(InputError, match="--shadow"):
            parse_shadow_spec(bad)
    names = ["frame_00/image.png", "frame_01/image.png"]
    assert frame_index(names, "frame_01/image.png") == 1
    assert frame_index(names, "1") == 1
    with pytest.raises(InputError, match="names 2 frames"):
        frame_index(names, "image.png")
    with pytest.raises(InputError, match="outside the 2 frames"):
        frame_index(names, "5")


@pytest.fixture(scope="module")
def plate_dir(tmp_path_factory):
    from datagen.shadow_plate import render_plate

    plate = sample_plate(np.random.default_rng(3), SIZE, HFOV)
    return render_plate(plate, tmp_path_factory.mktemp("plate") / "plate", samples=8), plate


def _estimate(*args):
    return subprocess.run([sys.executable, "-m", "estimator.cli", "estimate", *map(str, args)],
                          capture_output=True, text=True)


@pytest.mark.slow
def test_cli_shadow_on_a_rendered_plate(plate_dir, tmp_path):
    folder, plate = plate_dir
    out = tmp_path / "sun.json"
    r = _estimate(folder, "--poses", folder / "poses.json", "--shadow", plate.shadow_arg(), "--json", out)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert angular_error_deg(res["sun_world"], plate.sun_world) < 2.0
    assert res["cues"]["shadow"]["fired"] and res["cues"]["shadow"]["count"] == 1
    assert "cue shadow: fired" in r.stdout and "shadow 1 on image.png" in r.stdout
    # 3 px of click noise: still near (the shadow cue's width grows with the click precision)
    rng = np.random.default_rng(5)
    noisy = clicks_of(plate, 3.0, rng)
    arg = "image.png:" + ":".join(f"{x:.2f},{y:.2f}" for x, y in (noisy.base, noisy.top, noisy.tip))
    r = _estimate(folder, "--poses", folder / "poses.json", "--shadow", arg, "--click-px", "3", "--json", out)
    assert r.returncode == 0, r.stderr
    assert angular_error_deg(json.loads(out.read_text())["sun_world"], plate.sun_world) < 12.0


@pytest.mark.slow
def test_cli_shadow_refusals(plate_dir):
    folder, plate = plate_dir
    r = _estimate(folder, "--poses", folder / "poses.json", "--method", "four-stage", "--shadow", plate.shadow_arg())
    assert r.returncode == 2 and "--shadow" in r.stderr and "fused" in r.stderr
    b = plate.base_px
    r = _estimate(folder, "--poses", folder / "poses.json",
                  "--shadow", f"image.png:{b[0]},{b[1]}:{plate.top_px[0]},{plate.top_px[1]}:{b[0]},{b[1]}")
    assert r.returncode == 2 and "the base and the tip are the same point" in r.stderr
    r = _estimate(folder, "--poses", folder / "poses.json", "--shadow", "nope.png:1,2:3,4:5,6")
    assert r.returncode == 2 and "no frame 'nope.png'" in r.stderr
    # without poses the camera is taken as level, and the command says so
    r = _estimate(folder / "image.png", "--hfov", "60", "--shadow", plate.shadow_arg("0"))
    assert "taken as level" in r.stderr


def test_beside_a_shadow_a_sharp_pixel_cue_counts_at_most_a_sixteenth():
    """A sky fit 6 deg off with a 2 deg width pulls an exact 3 deg shadow half way; beside the shadow it votes
    with at least four times the shadow's width and moves the answer by at most a sixteenth of the gap."""
    from estimator.core.fusion import under_shadow

    plate = sample_plate(np.random.default_rng(4), SIZE, HFOV)
    truth = plate.sun_world
    shadow = shadow_cue([sun_from_shadow(plate.R_world_from_camera, clicks_of(plate), floor_deg=3.0)])
    near = sun_vector(plate.sun_elevation_deg + 6.0, plate.sun_azimuth_deg)
    sky = Cue("sky", True, near, 2.0, {}, vmf_loglik(near, 2.0))
    net = network_cue(truth, "e2e", 20.0)
    assert angular_error_deg(fuse([net, sky, shadow]).sun_world, truth) > 3.0
    widened = under_shadow(sky, shadow)
    assert widened.sigma_deg == pytest.approx(4 * shadow.sigma_deg) and widened.detail["beside_shadow"]
    assert angular_error_deg(fuse([net, widened, shadow]).sun_world, truth) < 1.5
    # a likelihood steeper than its stated width (a sky fit's, away from its peak) becomes a vote of that width
    steep = Cue("sky", True, near, 20.0, {}, vmf_loglik(near, 2.0))
    assert angular_error_deg(fuse([net, steep, shadow]).sun_world, truth) > 3.0
    assert angular_error_deg(fuse([net, under_shadow(steep, shadow), shadow]).sun_world, truth) < 1.5
    # widened, a cue that disagrees with the shadow beyond its own width is still reported
    far = sun_vector(plate.sun_elevation_deg + 25.0, plate.sun_azimuth_deg + 20.0)
    sharp = Cue("sky", True, far, 3.0, {}, vmf_loglik(far, 3.0))
    fused = fuse([net, under_shadow(sharp, shadow), shadow])
    assert angular_error_deg(fused.sun_world, truth) < 2.0
    assert any(r.startswith("the sky and shadow cues disagree") for r in fused.reasons)


def test_a_vague_shadow_does_not_outvote_a_sharp_cue():
    """Coarse clicks (or a short shadow in a small frame) give a shadow tens of degrees wide: it is then one cue
    among the others, so a sun in view 2 deg wide is not widened to four times the shadow's width."""
    from estimator.core.fusion import SHADOW_SHARP_DEG, under_shadow

    plate = sample_plate(np.random.default_rng(4), SIZE, HFOV)
    truth = plate.sun_world
    vague = shadow_cue([sun_from_shadow(plate.R_world_from_camera, clicks_of(plate), floor_deg=3.0, click_px=60.0)])
    assert vague.sigma_deg > SHADOW_SHARP_DEG
    off = sun_vector(plate.sun_elevation_deg + 20.0, plate.sun_azimuth_deg + 30.0)
    vague = Cue("shadow", True, off, vague.sigma_deg, vague.detail, vmf_loglik(off, vague.sigma_deg))
    sun = Cue("visible_sun", True, truth, 2.0, {}, vmf_loglik(truth, 2.0))
    assert under_shadow(sun, vague) is sun
    assert angular_error_deg(fuse([network_cue(truth, "e2e", 20.0), under_shadow(sun, vague), vague]).sun_world,
                             truth) < 1.0


def test_a_shadow_s_priority_fades_as_it_widens_without_a_cliff():
    """The least width a pixel cue takes beside a shadow is four times a sharp shadow's, then tapers to
    nothing at SHADOW_SHARP_DEG: no step anywhere, and an 8 deg shadow no longer widens a 2 deg sun in view to
    32 deg, so the fused answer stays nearer the sun than the shadow."""
    from estimator.core.fusion import SHADOW_SHARP_DEG, shadow_priority_width, under_shadow

    widths = np.array([shadow_priority_width(s) for s in np.arange(0.5, 14.0, 0.05)])
    assert np.max(np.abs(np.diff(widths))) < 0.5  # continuous
    assert shadow_priority_width(2.0) == pytest.approx(8.0) and shadow_priority_width(SHADOW_SHARP_DEG) == 0.0
    truth = sun_vector(30.0, 120.0)
    off = sun_vector(40.0, 135.0)
    sun = Cue("visible_sun", True, truth, 2.0, {}, vmf_loglik(truth, 2.0))
    gaps = []
    for s in (3.0, 8.0):
        shadow = Cue("shadow", True, off, s, {}, vmf_loglik(off, s))
        fused = fuse([under_shadow(sun, shadow), shadow])
        gaps.append((angular_error_deg(fused.sun_world, truth), angular_error_deg(fused.sun_world, off)))
    assert gaps[0][1] < gaps[0][0]  # a 3 deg shadow still decides
    assert gaps[1][0] < gaps[1][1]  # beside an 8 deg one, the 2 deg sun does
    assert under_shadow(sun, Cue("shadow", True, off, 9.9, {}, vmf_loglik(off, 9.9))).sigma_deg < 2.5


def test_a_top_off_the_vertical_is_named_and_the_floor_does_not_shrink_with_more_shadows():
    plate = sample_plate(np.random.default_rng(6), SIZE, HFOV)
    R = plate.R_world_from_camera
    exact = sun_from_shadow(R, clicks_of(plate), click_px=0.5)
    assert exact.top_miss_px < 1e-6
    leaning = ShadowClicks(plate.base_px, (plate.top_px[0] + 20.0, plate.top_px[1]), plate.tip_px, SIZE, HFOV)
    off = sun_from_shadow(R, leaning, click_px=0.5)
    assert off.top_miss_px > 15
    _, _, notes = combine_shadows([off])
    assert notes and "off the vertical through its base" in notes[0]
    # the same exact shadow clicked ten times: the click part shrinks, the 1 deg floor (a shared error) stays
    _, sigma, _ = combine_shadows([exact] * 10)
    assert exact.floor_deg <= sigma < exact.sigma_deg
