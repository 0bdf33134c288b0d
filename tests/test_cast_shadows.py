"""The cast-shadows cue (tier 1): long shadows drawn on a level ground through a posed camera give the axis
of the sun's azimuth, a ground without shadows says nothing, its likelihood reads the azimuth alone, its
calibration recovers a known width, and the fusion reads it only where its card names it."""

import numpy as np
import pytest

from estimator.core.cast_shadows import MIN_EDGES, axial_error_deg, axial_loglik, cast_shadow_cue
from estimator.core.cues import Cue, frame_directions
from estimator.core.errors import InputError, ModelError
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
    assert "cast_shadows" in fusion_settings()["cues"]  # the shipped card fuses it ...
    shipped = physical_cues(fo, names=fusion_settings()["cues"])
    assert [c.name for c in shipped] == [*FUSED_CUES, "cast_shadows"]
    assert shipped[-1].detail["edges_by"] == "classifier"  # ... its edges picked by the shipped classifier
    assert [c.name for c in physical_cues(fo)] == list(FUSED_CUES)  # a card that names none: the sky's cues
    monkeypatch.setattr(inference, "fusion_card", lambda: {"cues": ["sky", "cast_shadows"]})
    assert [c.name for c in physical_cues(fo, names=fusion_settings()["cues"])] == ["sky", "cast_shadows"]
    assert card_cues({}) == FUSED_CUES and card_cues({"cues": []}) == ()  # none named: the network alone
    for bad in ("sky", ["sky", "shadows"], None):
        with pytest.raises(ModelError, match="fusion card's cues"):
            card_cues({"cues": bad})


def _ground_passes(yaw_deg, shadow_az_deg, path_az_deg, shape=(120, 160), hfov=60.0, pitch=-35.0, seed=0):
    """A level ground with long shadow stripes along ``shadow_az_deg`` (in the shading) and painted stripes
    along ``path_az_deg`` (in the albedo: paths, kerbs); the 8-bit frame, its pose, its shading and normals."""
    rng = np.random.default_rng(seed)
    R = camera_pose(yaw_deg, pitch, 0.0)
    d = frame_directions(shape, hfov, R)
    ground = d[..., 2] < -0.02
    X = d[ground] / -d[ground][:, 2:3]

    def stripes(az, width, gap):
        a = np.array([np.sin(np.radians(az)), np.cos(np.radians(az))])
        across = X[:, 0] * a[1] - X[:, 1] * a[0]
        return np.abs((across + 50.0) % gap - gap / 2) < width / 2

    shade = np.ones(shape + (3,))
    shade[ground] = np.where(stripes(shadow_az_deg, 0.5, 1.6)[:, None], SHADE / LIT, 1.0)
    albedo = np.empty(shape + (3,))
    albedo[...] = [0.3, 0.5, 0.9]  # the sky, shading 1
    albedo[ground] = np.where(stripes(path_az_deg, 0.4, 2.3)[:, None], [0.09, 0.10, 0.13], LIT)  # asphalt
    albedo[ground] *= rng.uniform(0.9, 1.1, (int(ground.sum()), 1))
    img = albedo * shade
    srgb = np.where(img <= 0.0031308, 12.92 * img, 1.055 * np.clip(img, 0, None) ** (1 / 2.4) - 0.055)
    normal = np.zeros(shape + (3,))
    normal[...] = R.T @ np.array([0.0, 0.0, 1.0])  # one level ground, in camera coordinates
    return np.clip(np.round(255 * srgb), 0, 255).astype(np.uint8), R, shade * LIT, normal


def test_the_labels_tell_a_shadow_from_a_painted_edge():
    """A shadow's edge steps in the shading on one surface; a painted stripe's edge does not step there."""
    from estimator.core.cast_shadows import EDGE_FEATURES, edge_candidates
    from estimator.shadow_edges import frame_labels

    f, R, shading, normal = _ground_passes(0.0, 30.0, 120.0)
    X, y = frame_labels(f, 60.0, R, shading, normal)
    c = edge_candidates(f, 60.0, R)
    psi = c["psi"][~np.isnan(c["psi"])]
    # the labelled shadows run along the shadows' axis, the rest along the painted stripes'
    assert 0.2 < y.mean() < 0.8
    err_shadow = axial_error_deg(np.degrees(np.angle(np.mean(np.exp(2j * psi[y]))) / 2) % 180, sun_vector(0, 30))
    err_paint = axial_error_deg(np.degrees(np.angle(np.mean(np.exp(2j * psi[~y]))) / 2) % 180, sun_vector(0, 120))
    assert err_shadow < 5 and err_paint < 5
    # the colour rule passes both kinds (the asphalt is darker and bluer than the sunlit ground, as a shadow is)
    rule = X[:, EDGE_FEATURES.index("bluer")] > 0.6
    assert rule[y].mean() > 0.5 and rule[~y].mean() > 0.5


def test_the_labels_want_level_ground():
    """The cue projects every edge onto the ground: the same shadow on a wall (normals level with the horizon)
    is not labelled a shadow's edge."""
    from estimator.shadow_edges import frame_labels

    f, R, shading, normal = _ground_passes(0.0, 30.0, 120.0)
    assert frame_labels(f, 60.0, R, shading, normal)[1].any()
    wall = np.zeros_like(normal)
    wall[...] = R.T @ np.array([1.0, 0.0, 0.0])
    assert not frame_labels(f, 60.0, R, shading, wall)[1].any()


def test_the_classifier_runs_as_scikit_learn_does():
    from sklearn.neural_network import MLPClassifier

    from estimator.core.cast_shadows import EDGE_FEATURES, shadow_probability

    rng = np.random.default_rng(0)
    X = rng.normal(size=(400, len(EDGE_FEATURES)))
    y = X[:, 0] + 0.5 * X[:, 3] ** 2 > 0.5
    clf = MLPClassifier(hidden_layer_sizes=(8, 4), max_iter=500, random_state=0).fit(X, y)
    card = {"features": list(EDGE_FEATURES), "mean": [0.0] * len(EDGE_FEATURES), "scale": [1.0] * len(EDGE_FEATURES),
            "layers": [{"W": W.tolist(), "b": b.tolist()} for W, b in zip(clf.coefs_, clf.intercepts_)]}
    assert np.allclose(shadow_probability(X, card), clf.predict_proba(X)[:, 1], atol=1e-9)


def _write_sequence(folder, k, shadow_az, path_az):
    import json

    import imageio.v2 as iio

    from estimator.exr import write_exr

    frames = []
    for j, yaw in enumerate((0.0, 35.0)):
        f, R, shading, normal = _ground_passes(yaw + 17 * k, shadow_az, path_az, seed=10 * k + j)
        d = folder / f"frame_{j:02d}"
        d.mkdir(parents=True)
        iio.imwrite(d / "image.png", f)
        write_exr(d / "shading.exr", shading.astype(np.float32))
        write_exr(d / "normal.exr", normal.astype(np.float32))
        frames.append({"image": f"frame_{j:02d}/image.png", "R_world_from_camera": R.tolist()})
    (folder / "poses.json").write_text(json.dumps({"hfov_deg": 60.0, "frames": frames,
                                                   "sun_world": sun_vector(20, shadow_az + 180).tolist()}))


def test_the_trained_classifier_keeps_the_shadows_and_drops_the_paint(tmp_path):
    """Trained on renders' passes, the classifier keeps the shadows' edges and drops the painted ones, so the
    cue reads the shadows' axis where the colour rule reads a mixture."""
    import json

    from estimator.shadow_edges import train_shadow_edges

    rng = np.random.default_rng(1)
    for k in range(12):
        az = rng.uniform(0, 180)
        _write_sequence(tmp_path / "data" / f"seq_{k:06d}", k, az, az + rng.uniform(50, 130))
    card = train_shadow_edges([tmp_path / "data"], tmp_path / "edges.json", progress=False, log=lambda m: None)
    assert json.loads((tmp_path / "edges.json").read_text())["threshold"] == card["threshold"]
    h = card["holdout"]
    assert h["precision"] > 0.95 and h["recall"] > 0.7 and h["precision"] > h["rule_precision"] + 0.1
    frames, poses, _, _ = zip(*[_ground_passes(yaw, 40.0, 110.0, seed=99 + i) for i, yaw in enumerate((0, 40, 80))])
    sun = sun_vector(20, 220)
    learned = cast_shadow_cue(list(frames), list(poses), [60.0] * 3, card)
    rule = cast_shadow_cue(list(frames), list(poses), [60.0] * 3)
    assert learned.fired and axial_error_deg(learned.detail["axis_azimuth_deg"], sun) < 4
    assert not rule.fired or axial_error_deg(rule.detail["axis_azimuth_deg"], sun) > 8


def test_the_scene_cues_are_calibrated_across_scene_families_too():
    """The cast shadows were right to 5 deg in the validation family but half the time wrong elsewhere: with
    the other families' pieces (``scene_rows``) their fitted outlier rate rises; the sky's calibration, read
    from the validation family alone, does not move."""
    from types import SimpleNamespace

    from estimator.core.cues import vmf_loglik
    from estimator.core.fusion import cue_poses
    from estimator.core.geometry import camera_pose
    from estimator.eval_fused import fit_cue_calibration

    rng = np.random.default_rng(4)

    def row(axis_err, sky_err=None):
        az = rng.uniform(0, 360)
        truth = sun_vector(20.0, az)
        footage = SimpleNamespace(static=False, poses=[camera_pose(30.0 * k) for k in range(4)])
        cast = Cue("cast_shadows", True, None, 5.0, {"axial": True, "axis_azimuth_deg": (az + axis_err) % 180.0},
                   axial_loglik(np.radians(az + axis_err), 5.0))
        cues = [cast]
        if sky_err is not None:
            sky_sun = sun_vector(20.0 + sky_err, az)
            cues.append(Cue("sky", True, sky_sun, 3.0, {}, vmf_loglik(sky_sun, 3.0)))
        return {"footage": footage, "truth": truth, "R_f": cue_poses(footage)[1], "cues": cues,
                "nets": {n: SimpleNamespace(sun_world=truth) for n in ("e2e", "four-stage")}}

    park = [row(rng.normal(0, 5), rng.normal(0, 4)) for _ in range(60)]
    streets = [row(rng.normal(0, 5) if k % 2 else rng.uniform(0, 180)) for k in range(80)]
    alone = fit_cue_calibration(park)["moving"]
    both = fit_cue_calibration(park, streets)["moving"]
    assert alone["cast_shadows"]["outlier"] <= 0.05 < 0.3 <= both["cast_shadows"]["outlier"]
    assert both["cast_shadows"]["n"] == 140 and alone["cast_shadows"]["n"] == 60
    assert both["sky"] == alone["sky"]


def test_a_frame_that_cannot_be_read_is_refused_not_labelled_from_its_neighbour(tmp_path):
    """Each frame's labels come from its own passes: an unreadable frame stops the labelling in one line."""
    from estimator.shadow_edges import sequence_samples

    seq = tmp_path / "seq_000000"
    _write_sequence(seq, 0, 30.0, 100.0)
    X, y = sequence_samples(seq)
    assert len(y) == len(X) > 0
    (seq / "frame_00" / "image.png").write_bytes(b"not a png")
    with pytest.raises(InputError, match="unreadable frame"):
        sequence_samples(seq)


def test_a_palette_png_keeps_a_render_s_look_in_fewer_bytes(tmp_path):
    """Committed report pictures (the edges figure, the intrinsic grids) go through save_palette_png."""
    from PIL import Image

    from estimator.plots import save_palette_png

    f, _ = _ground_frame(0.0, 30.0)
    Image.fromarray(f).save(tmp_path / "rgb.png")
    out = save_palette_png(f, tmp_path / "p.png")
    back = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert Image.open(out).mode == "P" and out.stat().st_size < (tmp_path / "rgb.png").stat().st_size
    assert np.abs(back - f.astype(int)).mean() < 3.0
