"""Physical cues and their fusion (tier 1): the visible sun, the sky fit, the glare, the robust fusion and its
confidence, on skies rendered with the project's own models through random poses and camera pipelines."""

import numpy as np
import pytest

from estimator.core.camera_pipeline import apply
from estimator.core.crops import perspective_from_equirect, resize_to_width
from estimator.core.cues import (
    Cue,
    SUN_MIN_RADIUS_DEG,
    detect_sun_blob,
    frame_directions,
    level_pose,
    sky_cue,
    sky_mask,
    visible_sun_cue,
    vmf_loglik,
)
from estimator.core.fusion import fuse, network_cue
from estimator.core.geometry import (
    angular_error_deg,
    camera_pose,
    pixel_direction_camera,
    rotation_angle_deg,
    sun_vector,
)
from estimator.core.sky import LMParams, equirect_directions, render_lm, render_preetham


def _pipeline(rng, k, key=(0.1, 0.25), tone="srgb", bloom=0.01):
    return {
        "exposure_key": float(rng.uniform(*key)),
        "white_balance": list(rng.uniform(0.95, 1.05, 3)),
        "tone": tone,
        "blur_sigma_px": 0.3,
        "shot_noise": 0.003,
        "read_noise": 0.002,
        "jpeg_quality": 85,
        "noise_seed": int(k),
        "bloom": bloom,
    }


def _ground(pano, level=0.02):
    d = equirect_directions(pano.shape[1])
    pano[d[..., 2] < 0] = level * pano[d[..., 2] >= 0].mean()
    return pano


def _frames(pano, poses, hfov, rng, tone="srgb", width=160, size=(320, 240)):
    return [
        resize_to_width(
            apply(perspective_from_equirect(pano, R, hfov, *size), _pipeline(rng, k, tone=tone)), width
        )
        for k, R in enumerate(poses)
    ]


# ------------------------------------------------------------------------------------------ visible sun


def _sun_frame(el, az, yaw, pitch, hfov=60.0, seed=0, bloom=0.02):
    """A frame of the project's Lalonde-Matthews sky (sun disc and glare) over dark ground, auto-exposed
    (``bloom``: the lens glare, 0.02 is the strong end)."""
    p = LMParams(el, az, 3.0, w_sun=(4e4, 3.8e4, 3.5e4), w_sky=(0.3, 0.4, 0.6), beta=200.0, kappa=0.02)
    pano = _ground(render_lm(2048, p), 0.05)
    R = camera_pose(yaw, pitch)
    rng = np.random.default_rng(seed)
    img = resize_to_width(
        apply(perspective_from_equirect(pano, R, hfov, 320, 240), _pipeline(rng, seed, bloom=bloom)), 160
    )
    return img, R, sun_vector(el, az)


@pytest.mark.parametrize(
    "el,az,yaw,pitch", [(20.0, 100.0, 110.0, 10.0), (10.0, 250.0, 240.0, 12.0), (35.0, 10.0, 355.0, 20.0)]
)
def test_visible_sun_recovers_a_rendered_disc_within_a_degree(el, az, yaw, pitch):
    img, R, truth = _sun_frame(el, az, yaw, pitch)
    blob = detect_sun_blob(img, 60.0, R)
    assert blob is not None
    assert angular_error_deg(R @ blob["sun_camera"], truth) < 1.0
    cue = visible_sun_cue([img], [R], [60.0])
    assert cue.fired and angular_error_deg(cue.sun_world, truth) < 1.0


def test_a_small_disc_alone_in_a_plate_tilted_up_at_a_high_sun_is_read():
    # a sun 55 deg up, 10 deg below the centre of a plate pitched up 65 deg, with a faint lens glare: a disc of
    # a few pixels in a mid-grey bloom, the only clipped thing in the frame
    img, R, truth = _sun_frame(55.0, 30.0, 30.0, 65.0, bloom=0.005)
    blob = detect_sun_blob(img, 60.0, R)
    assert blob is not None and blob["alone"] and blob["radius_deg"] < SUN_MIN_RADIUS_DEG * 1.5
    assert angular_error_deg(R @ blob["sun_camera"], truth) < 1.0
    # without poses the plate is taken to be level, which puts this sun below the horizon: it is kept only
    # because that horizon is a guess
    L = level_pose()
    assert not visible_sun_cue([img], [L], [60.0]).fired
    cue = visible_sun_cue([img], [L], [60.0], poses_assumed=True)
    assert cue.fired and angular_error_deg(cue.sun_world, L @ R.T @ truth) < 1.0


def test_a_plate_without_poses_is_tilted_up_until_its_sky_lies_above_the_horizon():
    from estimator.core.fusion import cue_poses
    from estimator.footage import Footage

    def plate(pitch):
        img, R, truth = _sun_frame(35.0, 30.0, 30.0, pitch, bloom=0.005)
        fo = Footage([img] * 3, ["a", "b", "c"], [np.eye(3)] * 3, [60.0] * 3, True)
        return fo, cue_poses(fo)[1], R, truth

    # a level plate keeps the level pose; one pitched up 40 deg shows sky down to its bottom edge, 22 deg below
    # its centre, and is tilted up by at least that much (the least tilt that the sky allows, so at most 40)
    _, R_f, _, _ = plate(2.0)
    assert rotation_angle_deg(R_f @ level_pose().T) < 1.0
    fo, R_f, R, truth = plate(40.0)
    assert 20.0 <= rotation_angle_deg(R_f @ level_pose().T) <= 41.0
    # its sun's elevation in the cues' frame is then nearer the truth (35 deg) than the level guess's
    cue = visible_sun_cue(fo.frames, cue_poses(fo)[0], fo.hfovs, poses_assumed=True)
    assert cue.fired and angular_error_deg(R_f.T @ cue.sun_world, R.T @ truth) < 1.0
    el = lambda v: float(np.degrees(np.arcsin(v[2])))
    assert abs(el(cue.sun_world) - 35.0) < abs(el(level_pose() @ R.T @ truth) - 35.0) - 15.0


def test_a_lone_streak_or_a_dim_spot_is_not_a_sun():
    R = camera_pose(0.0, 5.0)
    streak = _sky_frame()
    streak[30, 60:67] = 255  # a sunlit wire or a contrail edge: alone, but a line
    streak[29:32, 58:69] = np.maximum(streak[29:32, 58:69], 170)
    dim = _sky_frame(0.3)
    dim[27:35, 57:65] = np.maximum(dim[27:35, 57:65], 110)
    dim[30:32, 60:62] = 255  # a lamp against a dusk sky: alone, round, in a glow, but a dim one (0.43)
    for img in (streak, dim):
        assert detect_sun_blob(img, 60.0, R) is None


def _lone_disc(img, cy, cx, glow=200):
    """A 2x2 clipped disc in a round glow of ``glow`` (8-bit) at (cy, cx) of ``img``, in place."""
    yy, xx = np.mgrid[: img.shape[0], : img.shape[1]]
    r = np.hypot(yy + 0.5 - cy, xx + 0.5 - cx)
    img[r < 4.5] = np.maximum(img[r < 4.5], glow)
    img[int(cy) - 1 : int(cy) + 1, int(cx) - 1 : int(cx) + 1] = 255
    return img


def test_a_small_disc_alone_needs_an_even_bloom_and_the_frames_clipped_pixels_to_itself():
    R = camera_pose(0.0, 5.0)
    assert detect_sun_blob(_lone_disc(_sky_frame(), 30, 80), 60.0, R) is not None  # the control: a small sun
    beside = _lone_disc(_sky_frame(), 30, 80)
    beside[20:40, 80:95] = (40, 60, 30)  # a tree's dark edge beside it: its glow is bright on one side only
    beside[30:32, 79:81] = 255
    crowded = _lone_disc(_sky_frame(), 30, 80)
    crowded[5:7, 10:13] = crowded[50:52, 140:143] = 255  # other clipped specks: it is not alone in its frame
    for img in (beside, crowded):
        assert detect_sun_blob(img, 60.0, R) is None


def test_a_glint_far_below_a_guessed_horizon_is_not_a_sun():
    # a lone round glint in a glow on the ground of a plate without poses, 18 deg below its level horizon: a
    # guessed pose keeps a disc down to -15 deg (a plate pitched up a little more than its sky shows), not this
    L = level_pose()
    img = _sky_frame()
    img[60:] = (110, 110, 100)
    img = _lone_disc(img, 103, 80)
    assert detect_sun_blob(img, 60.0, None) is not None  # what it would be without a horizon at all
    assert not visible_sun_cue([img], [L], [60.0], poses_assumed=True).fired


def _sky_frame(value=0.55):
    img = np.zeros((120, 160, 3), np.uint8)
    img[:60] = (np.array([0.55, 0.7, 0.95]) * 255 * value / 0.55).astype(np.uint8)
    img[60:] = (60, 70, 50)
    return img


def test_visible_sun_ignores_a_white_wall_a_glint_and_an_overcast_sky():
    R = camera_pose(0.0, 5.0)
    wall = _sky_frame()
    wall[30:100, 40:110] = 255  # a sunlit white facade: large, angular, hard-edged
    glint = _sky_frame()
    glint[90:93, 70:73] = 255  # a specular glint on the ground: no bloom, below the horizon
    overcast = np.full((120, 160, 3), 255, np.uint8)
    overcast[70:] = (80, 85, 80)  # a blown-out overcast sky
    for img in (wall, glint, overcast):
        assert detect_sun_blob(img, 60.0, R) is None
        assert not visible_sun_cue([img], [R], [60.0]).fired


# ------------------------------------------------------------------------------------------------ sky


def test_sky_mask_follows_the_rule_on_a_frame_with_sky_and_ground():
    img = _sky_frame()
    img[40:60, 100:120] = (40, 110, 30)  # a tree on the horizon
    R = camera_pose(0.0, 0.0)
    m = sky_mask(img, frame_directions(img.shape[:2], 60.0, R))
    assert m[:35].mean() > 0.9  # the open sky
    assert m[65:].mean() == 0  # the ground
    assert m[45:58, 103:117].mean() == 0  # the tree


def test_sky_fit_recovers_the_sun_of_the_analytic_sky_through_random_poses():
    """Six skies (sun 10 to 50 deg up), each seen by 8 random cameras with their own exposure, white balance,
    noise, lens glare and JPEG: the fit finds the sun to a few degrees; a low sun in a hazy sky is harder.
    The cameras develop at the estimators' working size (160 x 120), where noise and JPEG bite hardest, and
    a smooth analytic sky needs no more than a 512-pixel panorama (a quarter of the cost of 320 x 240 from
    1024; the figures: median 1.1 deg, worst 25.7 deg, against 0.9 and 22.8). Since only bluish sky pixels are
    fitted (SKY_BLUISH, chosen on the physically based validation skies, where it lowered the fused mean error
    and the confidence's Brier score), the whitish sky around the sun of Preetham's model is left out: median
    3.5 deg here."""
    errors = []
    for seed in range(1, 7):
        rng = np.random.default_rng(seed)
        el, az, T = float(rng.uniform(10, 50)), float(rng.uniform(0, 360)), float(rng.uniform(2.2, 5))
        truth = sun_vector(el, az)
        pano = _ground(render_preetham(512, truth, T))
        poses = [
            camera_pose(float(rng.uniform(0, 360)), float(rng.uniform(0, 15)), float(rng.uniform(-2, 2)))
            for _ in range(8)
        ]
        cue = sky_cue(_frames(pano, poses, 60.0, rng, size=(160, 120)), poses, [60.0] * 8)
        assert cue.fired and cue.detail["r2"] > 0.6, cue.detail
        errors.append(float(angular_error_deg(cue.sun_world, truth)))
    assert np.median(errors) < 5.0, errors
    assert max(errors) < 30.0, errors


def test_sky_fit_does_not_fire_on_an_overcast_or_missing_sky():
    R = camera_pose(30.0, 0.0)
    flat = _sky_frame(0.8)  # uniform sky: no gradient to read
    assert not sky_cue([flat] * 4, [R] * 4, [60.0] * 4).fired
    ground = np.full((120, 160, 3), (70, 80, 60), np.uint8)  # looking down at the ground
    cue = sky_cue([ground] * 4, [camera_pose(30.0, -40.0)] * 4, [60.0] * 4)
    assert not cue.fired and "sky" in cue.detail["reason"]


# ---------------------------------------------------------------------------------------------- fusion


def _cue(name, v, sigma):
    v = np.asarray(v, float) / np.linalg.norm(v)
    return Cue(name, True, v, sigma, {}, vmf_loglik(v, sigma))


def test_a_confident_cue_dominates_the_fusion():
    truth = sun_vector(12.0, 250.0)
    net = network_cue(sun_vector(60.0, 200.0), "e2e", 30.0)  # the network's usual "sun overhead"
    sun = _cue("visible_sun", truth, 1.5)
    f = fuse([net, sun])
    assert angular_error_deg(f.sun_world, truth) < 1.0
    assert f.cues[1].weight > 0.99 and not f.uncertain and f.confidence > 0.8
    assert sun.weight == 0.0 and net.weight == 0.0  # the cues given are left alone: the result holds copies
    alone = fuse([network_cue(sun_vector(60.0, 200.0), "e2e", 30.0)])
    assert alone.uncertain and alone.confidence < f.confidence  # no physical cue: uncertain, in words
    assert any("no physical cue" in r for r in alone.reasons)


def test_conflicting_cues_raise_uncertain_and_lower_the_confidence():
    a, b = sun_vector(15.0, 90.0), sun_vector(40.0, 200.0)
    net = network_cue(sun_vector(45.0, 150.0), "e2e", 30.0)
    agree = fuse([net, _cue("visible_sun", a, 2.0), _cue("sky", a, 4.0)])
    clash = fuse([net, _cue("visible_sun", a, 2.0), _cue("sky", b, 4.0)])
    assert not agree.uncertain
    assert clash.uncertain and any("disagree" in r for r in clash.reasons)
    assert clash.confidence < agree.confidence - 0.3


def test_fusion_keeps_a_sharp_peak_between_grid_points():
    """A 1-degree cue must be integrated on its own fine cap, not lost between coarse grid points."""
    v = sun_vector(33.3, 123.4)
    f = fuse([network_cue(sun_vector(50.0, 100.0), "e2e", 30.0), _cue("visible_sun", v, 1.0)])
    assert angular_error_deg(f.sun_world, v) < 0.5
    assert f.confidence > 0.9


def test_the_answer_is_where_the_posterior_holds_most_not_its_thinnest_spike():
    """A posterior of a thin spike (0.4 deg) holding 30 % beside a hump (8 deg) holding 70 %: the raw maximum
    is the spike, the answer (the mode smoothed at ANSWER_KERNEL_DEG) the hump; a lone sharp peak stays put."""
    from estimator.core.cues import candidate_directions, cap_directions
    from estimator.core.fusion import smoothed_mode

    dirs = np.concatenate([candidate_directions(4000, 0.0), cap_directions(sun_vector(20.0, 40.0), 2.0, 200)])
    spike, hump = sun_vector(20.0, 40.0), sun_vector(35.0, 160.0)
    p_spike = np.exp((dirs @ spike - 1) / np.radians(0.4) ** 2)
    p_hump = np.exp((dirs @ hump - 1) / np.radians(8.0) ** 2)
    p = 0.3 * p_spike / p_spike.sum() + 0.7 * p_hump / p_hump.sum()
    assert angular_error_deg(dirs[int(np.argmax(p))], spike) < 1.0  # what the raw maximum answered
    assert angular_error_deg(smoothed_mode(dirs, dirs, p), hump) < 3.0
    alone = p_spike / p_spike.sum()
    assert angular_error_deg(smoothed_mode(dirs, dirs, alone), spike) < 0.3


def test_a_sun_in_view_beside_a_sky_fit_stays_on_its_disc():
    """A 0.5 deg sun with a sky fit 3 deg from it: overlapping caps weight the posterior's samples unevenly, and
    the smoothed pick alone landed up to 1.5 deg off the disc (a review's finding); the likelihood places it."""
    rng = np.random.default_rng(3)
    errors = []
    for _ in range(30):
        el, az = float(rng.uniform(5, 60)), float(rng.uniform(0, 360))
        sun, sky = sun_vector(el, az), sun_vector(el + 3.0, az)
        net = network_cue(sun_vector(el + 20.0, az + 30.0), "e2e", 20.0)
        errors.append(angular_error_deg(fuse([net, _cue("visible_sun", sun, 0.5), _cue("sky", sky, 6.0)]).sun_world,
                                        sun))
    assert max(errors) < 0.5, max(errors)  # the refinement cap's spacing; the smoothed pick alone: 0.95


def test_pixel_rays_of_the_blob_rule_match_the_pinhole_model():
    # detect_sun_blob reports pixel centres; pixel_direction_camera is the estimators' one pinhole model
    d = pixel_direction_camera(80.0, 60.0, 160, 120, 60.0)
    assert np.allclose(d, [0, 0, -1])


# ---------------------------------------------------------------------------------------------- glare


def test_glare_points_at_the_clipped_sky_and_ignores_an_overcast_one():
    from estimator.core.cues import gather_sky, glare_cue

    R = camera_pose(30.0, 10.0)
    img = _sky_frame()
    img[8:26, 104:134] = 255  # a large, ragged glare in the sky, too big for a sun disc
    img[8:12, 134:140] = 255
    cue = glare_cue(gather_sky([img], [R], [60.0]))
    assert cue.fired and cue.detail["frames_with_glare"] == 1
    ys, xs = np.nonzero(np.all(img[:60] == 255, axis=-1))
    toward = R @ pixel_direction_camera(xs.mean() + 0.5, ys.mean() + 0.5, 160, 120, 60.0)
    assert angular_error_deg(cue.sun_world, toward) < 2.0  # where the clipped sky is, not the frame centre
    assert angular_error_deg(cue.sun_world, R @ np.array([0.0, 0.0, -1.0])) > 10.0
    assert 3.0 < cue.sigma_deg < 60.0  # a broad cue: wider than a disc, but it says where
    assert not glare_cue(gather_sky([_sky_frame()], [R], [60.0])).fired  # nothing clipped
    overcast = np.full((120, 160, 3), 255, np.uint8)
    overcast[70:] = (80, 85, 80)  # blown out from edge to edge: says nothing of the sun
    assert not glare_cue(gather_sky([overcast], [R], [60.0])).fired


def test_fusing_twice_gives_the_same_answer_and_leaves_its_inputs_alone():
    """apply_cues returns a new result: the network result and the cues it is given keep their frame, so a
    second fusion of the same inputs (the calibration fuses each sequence once per setting) is the same."""
    from types import SimpleNamespace

    from estimator.core.four_stage import SequenceResult
    from estimator.core.fusion import apply_cues
    from estimator.core.geometry import elevation_azimuth

    truth = sun_vector(25.0, 140.0)
    L = camera_pose(0.0, 0.0)  # a static, unposed camera: the fusion works in the level frame L
    net_world = L.T @ sun_vector(50.0, 120.0)  # the network's answer in the footage's world (the camera's)
    el, az = elevation_azimuth(net_world)
    res = SequenceResult(net_world.copy(), float(el), float(az), 5.0, [], method="e2e", timings={"network_s": 0.1})
    footage = SimpleNamespace(static=True, poses=[np.eye(3)] * 3)
    cues = [_cue("visible_sun", truth, 2.0), _cue("sky", truth, 8.0)]
    kept = [c.sun_world.copy() for c in cues]
    a = apply_cues(res, footage, cues=cues, network_sigma_deg=20.0)
    b = apply_cues(res, footage, cues=cues, network_sigma_deg=20.0)
    assert a is not res and res.method == "e2e" and res.confidence is None
    assert np.allclose(res.sun_world, net_world)
    assert all(np.allclose(c.sun_world, k) for c, k in zip(cues, kept)) and all(c.weight == 0 for c in cues)
    assert np.allclose(a.sun_world, b.sun_world) and a.confidence == b.confidence
    assert angular_error_deg(L @ a.sun_world, truth) < 1.0  # the fused sun, back in the footage's frame
    assert a.method == "fused" and a.network_method == "e2e"
    vis = next(c for c in a.cues if c.name == "visible_sun")
    assert angular_error_deg(vis.sun_world, L.T @ truth) < 1e-6  # cues reported in the footage's frame


def test_the_numpy_morphology_gives_what_scipy_ndimage_gives():
    """The cues' box mean, erosion and labelling (estimator/core/morphology.py) replace scipy.ndimage's on
    the estimate path; they must agree with it exactly, labels numbered alike (the sun-blob rule ranks
    components by area, ties by label)."""
    from scipy import ndimage

    from estimator.core.morphology import box_mean3, connected_to_top, erode4, label4

    rng = np.random.default_rng(5)
    for trial in range(40):
        h, w = int(rng.integers(1, 40)), int(rng.integers(1, 60))
        m = rng.random((h, w)) < rng.uniform(0.2, 0.8)
        if trial % 5 == 0:  # a snake: one long component, many passes
            m = np.zeros((h, w), bool)
            m[::2] = True
            m[1::4, -1] = m[3::4, 0] = True
        want, n = ndimage.label(m)
        got, k = label4(m)
        assert k == n and np.array_equal(got, want), trial
        assert np.array_equal(erode4(m), ndimage.binary_erosion(m)), trial
        top = max(1, h // 10)
        ids = set(np.unique(want[:top])) - {0}
        assert np.array_equal(connected_to_top(m, top), np.isin(want, list(ids))), trial
        a = rng.normal(size=(h, w))
        np.testing.assert_allclose(box_mean3(a), ndimage.uniform_filter(a, 3), rtol=0, atol=1e-12)


def test_a_bright_spot_that_the_other_frames_do_not_see_is_not_the_sun():
    """A pan over a real disc: every frame that sees its direction detects it, and the cue fires. A bright gap
    among leaves pasted into one frame of a pan of a sunless view is unconfirmed by the frames beside it that
    look the same way, and the cue does not fire; alone (a single frame) nothing can refute it."""
    yaws = (95.0, 100.0, 105.0, 110.0)
    shots = [_sun_frame(20.0, 100.0, y, 10.0, seed=k) for k, y in enumerate(yaws)]
    cue = visible_sun_cue([f for f, _, _ in shots], [R for _, R, _ in shots], [60.0] * 4)
    assert cue.fired and cue.detail["frames_detected"] >= 3 and "unconfirmed" not in cue.detail
    assert angular_error_deg(cue.sun_world, shots[0][2]) < 1.0
    # the same pan, the sun moved out of view (behind the camera): one frame gets the disc pasted in
    dark = [_sun_frame(20.0, 280.0, y, 10.0, seed=k) for k, y in enumerate(yaws)]
    imgs = [f.copy() for f, _, _ in dark]
    imgs[1][:60] = shots[1][0][:60]  # the top of a frame that showed a disc: a bright blob in one frame only
    poses = [R for _, R, _ in dark]
    assert detect_sun_blob(imgs[1], 60.0, poses[1]) is not None
    cue = visible_sun_cue(imgs, poses, [60.0] * 4)
    assert not cue.fired and cue.detail["unconfirmed"] == 1 and "leaves" in cue.detail["reason"]
    assert visible_sun_cue(imgs[1:2], poses[1:2], [60.0]).fired
    # two frames that look the same way: the one without the blob refutes it (a frame never confirms itself)
    two = visible_sun_cue(imgs[:2], poses[:2], [60.0] * 2)
    assert not two.fired and two.detail["unconfirmed"] == 1
    # a walk down a lane looks one way (one distinct view) but moves: its other frames refute the blob too,
    # where a locked-off camera's frames, one view, cannot
    lane = [imgs[1], dark[0][0], dark[2][0], dark[3][0]]
    ahead = [poses[1]] * 4
    walk = visible_sun_cue(lane, ahead, [60.0] * 4, one_view=False)
    assert not walk.fired and walk.detail["unconfirmed"] == 1
    assert visible_sun_cue(lane, ahead, [60.0] * 4).fired  # taken as one view: nothing to refute it with
    from types import SimpleNamespace

    from estimator.core.fusion import physical_cues

    walking = SimpleNamespace(frames=lane, poses=ahead, hfovs=[60.0] * 4, static=False)
    assert not physical_cues(walking, names=("visible_sun",))[0].fired  # posed footage is not one view
