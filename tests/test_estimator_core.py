"""Four-stage estimator internals: crops, projection, aggregation, losses, models, export (no Blender)."""

import numpy as np
import pytest
import torch

from estimator.core.aggregate import aggregate
from estimator.core.crops import perspective_from_equirect, sample_crops
from estimator.core.errors import InputError
from estimator.core.geometry import angular_error_deg, camera_pose, camera_to_world, pixel_direction_camera
from estimator.core.sky import equirect_directions
from estimator.losses import sun_losses
from estimator.models import SUNNET_CONFIGS, build_sunnet


def test_aggregation_rejects_outliers():
    rng = np.random.default_rng(0)
    truth = np.array([0.3, 0.2, 0.93])
    truth /= np.linalg.norm(truth)
    inl = truth + rng.normal(scale=0.05, size=(20, 3))
    out = rng.normal(size=(12, 3))
    v = np.concatenate([inl, out])
    a = aggregate(v, seed=1)
    assert angular_error_deg(a.direction, truth) < 3.0
    assert angular_error_deg(a.mean_all, truth) > angular_error_deg(a.direction, truth)
    assert a.inliers.sum() == 16 and a.inliers[:20].sum() >= 15  # contamination 0.5: half kept, nearly all true
    assert np.isclose(np.linalg.norm(a.direction), 1.0)
    b = aggregate(v, seed=1)
    assert np.array_equal(a.direction, b.direction)
    assert a.spread_deg == pytest.approx(np.mean(angular_error_deg(v / np.linalg.norm(v, axis=1)[:, None], a.direction)))
    with pytest.raises(InputError):
        aggregate(np.zeros((0, 3)))


def test_aggregation_does_not_depend_on_how_the_world_axes_are_named():
    """The same estimates in a rotated world frame give the same answer, rotated: the add-on's world (the scene
    camera) and the CLI's (the first frame's camera) differ by a rotation, and a static plate must agree. The
    frame the forest and the mean shift run in (canonical_frame) carries the equivariance: it is checked on
    many point sets, and the whole aggregation (the costly forest and mean shift) on a few of them, small to
    large."""
    from scipy.spatial.transform import Rotation

    from estimator.core.aggregate import canonical_frame

    rng = np.random.default_rng(3)
    for trial in range(20):
        n = int(rng.integers(4, 40))
        centre = rng.normal(size=3)
        v = centre / np.linalg.norm(centre) + rng.normal(scale=0.6, size=(n, 3))  # widely spread, as a weak net
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        Q = Rotation.random(random_state=trial).as_matrix()
        # the canonical coordinates of the points are the same in either world frame
        assert np.allclose(v @ canonical_frame(v).T, (v @ Q.T) @ canonical_frame(v @ Q.T).T, atol=1e-9)
        if trial in (0, 7, 13):
            a, b = aggregate(v, seed=trial), aggregate(v @ Q.T, seed=trial)
            assert np.array_equal(a.inliers, b.inliers)
            assert angular_error_deg(Q @ a.direction, b.direction) < 1e-6


def test_crop_angles_and_rotation():
    crops = sample_crops((240, 320), 60.0, 10, np.random.default_rng(0))
    for c in crops:
        x0, y0, x1, y1 = c.box
        assert 0 <= x0 < x1 <= 320 and 0 <= y0 < y1 <= 240 and x1 - x0 == y1 - y0
        centre = pixel_direction_camera((x0 + x1) / 2, (y0 + y1) / 2, 320, 240, 60.0)
        assert angular_error_deg(c.R_camera_from_crop @ [0, 0, -1], centre) < 1e-6
        assert np.sign(c.h_angle_deg) == np.sign(centre[0]) and np.sign(c.v_angle_deg) == np.sign(centre[1])
    too_small = "30x20 pixels .* too small to read: its shorter side needs at least 46 px"
    with pytest.raises(InputError, match=too_small):
        sample_crops((20, 30), 60.0, 2, np.random.default_rng(0))


def test_perspective_from_equirect_matches_ray_directions():
    pano = equirect_directions(1024).astype(np.float64)  # each pixel holds its own world direction
    R = camera_pose(123.0, 7.0, 2.0)
    view = perspective_from_equirect(pano, R, 60.0, 64, 48)
    u, v = np.meshgrid(np.arange(64) + 0.5, np.arange(48) + 0.5)
    rays = camera_to_world(pixel_direction_camera(u, v, 64, 48, 60.0), R)
    assert np.percentile(angular_error_deg(view, rays), 99) < 0.3  # bilinear, 0.35 deg per pano pixel


def test_losses():
    t = torch.tensor([[0.0, 0.6, -0.8], [1.0, 0.0, 0.0]])
    zero = sun_losses(t.clone(), t)
    assert float(zero["total"]) == pytest.approx(0.0, abs=1e-7)
    wrong = sun_losses(-t, t)
    assert float(wrong["cosine"]) == pytest.approx(2.0)
    assert float(wrong["hemi"]) > 0  # the first is below the horizon
    longer = sun_losses(2 * t, t)
    assert float(longer["norm"]) == pytest.approx(1.0) and float(longer["cosine"]) == pytest.approx(0.0, abs=1e-7)
    up = torch.tensor([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    assert float(sun_losses(t, t, up)["hemi"]) == pytest.approx(0.4)  # -z of the first, 0 for the second


def test_decoupled_loss_is_zero_at_the_truth_and_grows_with_either_angle():
    up = torch.tensor([[0.0, 0.0, 1.0]]).repeat(3, 1)
    t = torch.tensor([[0.0, 0.97, 0.243], [0.6, 0.0, 0.8], [0.8, 0.6, 0.0]])
    assert float(sun_losses(t.clone(), t, up, "decoupled")["total"]) == pytest.approx(0.0, abs=1e-5)
    rotated = t[:, [1, 0, 2]] * torch.tensor([-1.0, 1.0, 1.0])  # azimuth turned by 90 deg, same elevation
    lifted = torch.nn.functional.normalize(t + torch.tensor([0.0, 0.0, 0.5]), dim=1)
    r, lf = sun_losses(rotated, t, up, "decoupled"), sun_losses(lifted, t, up, "decoupled")
    assert float(r["elevation"]) == pytest.approx(0.0, abs=1e-5) and float(r["azimuth"]) > 0.3
    assert float(lf["elevation"]) > 0.1 and float(lf["azimuth"]) == pytest.approx(0.0, abs=1e-5)
    with pytest.raises(ValueError, match="unknown sun loss"):
        sun_losses(t, t, up, "l2")


@pytest.mark.parametrize("kind, expected_elevation", [("eq4.4", 90.0), ("decoupled", 10.0)])
def test_an_unknown_azimuth_pulls_the_thesis_loss_to_the_zenith_and_not_the_decoupled_one(kind, expected_elevation):
    """One answer for suns 10 deg high at every azimuth: Eq. 4.4's cosine is best answered overhead, the
    decoupled loss keeps the elevation (the crop network's collapse to "sun overhead" on footage)."""
    az = torch.linspace(0, 2 * np.pi, 37)[:-1]
    el = torch.tensor(np.radians(10.0), dtype=torch.float32)
    target = torch.stack([torch.cos(el) * torch.cos(az), torch.cos(el) * torch.sin(az), torch.sin(el).expand_as(az)], 1)
    up = torch.tensor([[0.0, 0.0, 1.0]]).repeat(len(az), 1)
    p = torch.tensor([0.5, 0.2, 0.3], requires_grad=True)
    opt = torch.optim.Adam([p], lr=0.05)  # 300 steps reach both answers (90.0 and 9.2 deg; 800 at 0.02: 9.9)
    for _ in range(300):
        opt.zero_grad()
        sun_losses(p.expand(len(az), 3), target, up, kind)["total"].backward()
        opt.step()
    got = float(np.degrees(np.arcsin(p[2].item() / p.norm().item())))
    assert got == pytest.approx(expected_elevation, abs=3.0)


@pytest.mark.parametrize("name", list(SUNNET_CONFIGS))
def test_registered_models_forward(name):
    m = build_sunnet(name).eval()
    s = m.cfg.input_size
    with torch.no_grad():
        y = m(torch.rand(2, 3, s, s))
    assert y.shape == (2, 3) and torch.isfinite(y).all()
    if name == "paper":
        assert len(m.cfg.blocks) == 8 and s == 256


def test_onnx_export_matches_torch(tmp_path):
    from estimator.checkpoints import export_onnx
    from estimator.core.inference import OnnxSunNet

    torch.manual_seed(0)
    m = build_sunnet("compact").eval()
    path = export_onnx(m, tmp_path / "m.onnx", 64)
    x = np.random.default_rng(0).random((5, 3, 64, 64), dtype=np.float32)
    with torch.no_grad():
        ref = m(torch.from_numpy(x)).numpy()
    got = OnnxSunNet(path).predict(x)
    assert np.abs(got - ref).max() < 1e-4


def test_corrupt_model_is_a_clear_error(tmp_path):
    from estimator.core.errors import ModelError
    from estimator.core.inference import load_model

    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"garbage")
    with pytest.raises(ModelError, match="not a valid ONNX"):
        load_model(bad)
    with pytest.raises(ModelError, match="does not exist"):
        load_model(tmp_path / "missing.onnx")


def test_shipped_model_loads_and_predicts_unit_vectors():
    from estimator.core.inference import DEFAULT_MODEL, load_model

    assert DEFAULT_MODEL.is_file() and DEFAULT_MODEL.stat().st_size < 8e6
    m = load_model()
    y = m.predict(np.random.default_rng(0).random((4, 3, m.input_size, m.input_size), dtype=np.float32))
    assert y.shape == (4, 3) and np.allclose(np.linalg.norm(y, axis=1), 1.0, atol=0.2)
    assert m.card["work_width"] > 0 and "val_median_deg" in m.card
