"""The end-to-end Transformer (Sec. 4.2.2): network, encodings, parameter codec, alignment, losses, training,
ONNX export, ``sunlit estimate --method e2e`` and ``sunlit eval estimator --method e2e``."""

import csv
import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest
import torch
from synthetic import pano_dataset, sequence

from estimator.core.e2e import (
    PARAM_NAMES,
    ParamCodec,
    aggregate_tokens,
    frame_indices,
    lm_vector,
    sky_block,
    tokens_for_frames,
)
from estimator.core.errors import InputError
from estimator.core.geometry import angular_error_deg, camera_pose, sun_vector, world_to_camera
from estimator.core.posenc import stacked_encoding
from estimator.models import build_e2e
from estimator.models.e2e import align_mean
from estimator.train_e2e import light_losses, load_train_config, train

pytestmark = pytest.mark.slow  # Blender, training or the add-on: left out of `make test-fast`


@pytest.fixture(scope="module")
def panos(tmp_path_factory):
    return pano_dataset(tmp_path_factory.mktemp("e2e-panos") / "ds", 12)


@pytest.fixture(scope="module")
def run(panos, tmp_path_factory):
    out = tmp_path_factory.mktemp("e2e-run") / "run"
    cfg = replace(load_train_config(preset="tiny"), epochs=2, steps_per_epoch=3)
    card = train(cfg, [panos], out, progress=False, log=lambda m: None)
    return out, card


def test_network_takes_any_number_of_tokens_and_is_permutation_equivariant():
    torch.manual_seed(0)
    m = build_e2e("tiny").eval()
    s, w = m.cfg.input_size, m.cfg.width
    for t in (1, 4, 37):
        assert m(torch.rand(2, t, 3, s, s), torch.rand(2, t, w)).shape == (2, t, 12)
    x, pe = torch.rand(1, 6, 3, s, s), torch.rand(1, 6, w)
    perm = torch.tensor([3, 1, 5, 0, 2, 4])
    with torch.no_grad():
        a, b = m(x, pe), m(x[:, perm], pe[:, perm])
    assert torch.allclose(a[:, perm], b, atol=1e-5)  # attention sees a set; order only through the encoding
    with torch.no_grad():
        c = m(x, pe + 0.5)
    assert not torch.allclose(a, c, atol=1e-3)  # the positional encoding reaches the output


def test_paper_config_is_the_thesis_transformer():
    from estimator.models import E2E_CONFIGS

    p = E2E_CONFIGS["paper"]
    assert (p.backbone, p.width, p.layers, p.heads, p.mlp, p.dropout) == ("resnet18", 512, 4, 4, 1024, 0.2)


def test_positional_encoding_kinds():
    yaw = np.radians([0.0, 359.9, 180.0])
    cyc = stacked_encoding(yaw, np.zeros(3), np.zeros(3), 48, kind="cyclic")
    sin = stacked_encoding(yaw, np.zeros(3), np.zeros(3), 48, kind="sinusoidal")
    assert np.abs(cyc[0] - cyc[1]).max() < 1e-2  # 0 and 359.9 deg: nearly the same code
    assert np.abs(sin[0] - sin[1]).max() > 0.5  # the standard encoding is not periodic
    assert not np.any(stacked_encoding(yaw, yaw, yaw, 48, kind="none"))
    with pytest.raises(InputError, match="unknown kind"):
        stacked_encoding(yaw, yaw, yaw, 48, kind="learned")


def test_param_codec_round_trip_and_normalisation():
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(1e4, 2e5, (50, 3)), rng.uniform(0.3, 4, (50, 3)), rng.uniform(50, 300, 50),
                         rng.uniform(0.01, 0.05, 50), rng.uniform(2, 8, 50)])
    codec = ParamCodec.fit(p)
    z = codec.encode(p)
    assert np.allclose(z.mean(axis=0), 0, atol=1e-9) and np.allclose(z.std(axis=0), 1, atol=1e-6)
    assert np.allclose(codec.decode(z), p, rtol=1e-9)
    again = ParamCodec.from_dict(json.loads(json.dumps(codec.as_dict())))
    assert np.allclose(again.decode(z), p)
    with pytest.raises(InputError, match="positive"):
        codec.encode(np.r_[p[0, :6], -1.0, p[0, 7:]])
    lm = {"w_sun": [1, 2, 3], "w_sky": [4, 5, 6], "beta": 7, "kappa": 8, "turbidity": 9}
    assert lm_vector(lm).tolist() == list(range(1, 10)) and len(PARAM_NAMES) == 9
    assert sky_block(lm_vector(lm))["turbidity"] == 9 and sky_block(np.r_[np.ones(8), 40.0])["turbidity"] == 10.0


def test_alignment_brings_camera_estimates_to_the_world_frame():
    sun = sun_vector(30, 250)
    poses = [camera_pose(yaw, pitch) for yaw, pitch in ((10, 0), (100, 5), (230, -8), (300, 3))]
    R = np.stack([p for p in poses for _ in range(3)])
    out = np.zeros((12, 12))
    out[:, :3] = [world_to_camera(sun, r) for r in R]
    out[:, 3:] = np.arange(12)[:, None]
    d, params, tok = aggregate_tokens(out, R)
    assert angular_error_deg(d, sun) < 1e-9 and np.allclose(tok, sun)
    assert np.allclose(params, 5.5)
    s, p, _ = align_mean(torch.from_numpy(out[None]), torch.from_numpy(R[None]))  # training's copy agrees
    assert np.allclose(s.numpy()[0], sun) and np.allclose(p.numpy(), 5.5)


def test_tokens_carry_pose_and_crop_angles():
    frames = [np.full((60, 80, 3), 128, np.uint8)] * 3
    poses = [camera_pose(y) for y in (0, 90, 180)]
    tok = tokens_for_frames(frames, poses, [60.0] * 3, 4, 16, 48, np.random.default_rng(0))
    assert tok.crops.shape == (12, 3, 16, 16) and tok.posenc.shape == (12, 48)
    assert tok.frame.tolist() == [0] * 4 + [1] * 4 + [2] * 4
    assert np.allclose(tok.R_world_from_camera[5], poses[1])
    assert not np.allclose(tok.posenc[0, :16], tok.posenc[4, :16])  # yaw part differs between frames
    assert np.allclose(tok.posenc[0, :16], tok.posenc[1, :16])  # and is shared within a frame
    assert frame_indices(40, 8) == [0, 6, 11, 17, 22, 28, 33, 39] and frame_indices(3, 8) == [0, 1, 2]


def test_light_loss_terms():
    sun = torch.tensor([[0.0, 0.6, 0.8]])
    p = torch.zeros(1, 9)
    t = light_losses(sun, p, sun, p, torch.tensor([True]), True)
    assert float(t["total"]) < 1e-6
    t = light_losses(sun, p + 1.0, sun, p, torch.tensor([True]), True)
    assert abs(float(t["param"]) - 1.0) < 1e-6 and abs(float(t["total"]) - 1.0) < 1e-6
    assert float(light_losses(sun, p + 1.0, sun, p, torch.tensor([False]), True)["total"]) < 1e-6  # no truth
    assert float(light_losses(sun, p + 1.0, sun, p, torch.tensor([True]), False)["total"]) < 1e-6  # loss: sun
    below = torch.tensor([[0.0, 0.6, -0.8]])
    assert float(light_losses(below, p, sun, p, torch.tensor([True]), True)["hemi"]) > 0.7


def test_training_overfits_one_batch():
    """The network, the alignment and L_light together can learn: loss on one fixed batch falls a lot."""
    torch.manual_seed(0)
    m = build_e2e("tiny")
    rng = np.random.default_rng(0)
    b, t = 4, 6
    x = torch.rand(b, t, 3, 32, 32)
    pe = torch.rand(b, t, 48)
    R = torch.from_numpy(np.stack([[camera_pose(rng.uniform(0, 360)) for _ in range(t)] for _ in range(b)])).float()
    sun = torch.from_numpy(np.stack([sun_vector(rng.uniform(10, 80), rng.uniform(0, 360)) for _ in range(b)])).float()
    par = torch.randn(b, 9)
    has = torch.ones(b, dtype=torch.bool)
    opt = torch.optim.Adam(m.parameters(), 3e-3)
    losses = []
    for _ in range(150):
        s, p, _ = align_mean(m(x, pe), R)
        loss = light_losses(s, p, sun, par, has, True)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.2 * losses[0]


def test_train_writes_the_run_and_an_onnx_that_matches_torch(run):
    out, card = run
    for f in ("config.yaml", "log.csv", "last.pt", "best.pt", "model.onnx", "model.json"):
        assert (out / f).is_file(), f
    rows = list(csv.DictReader(open(out / "log.csv")))
    assert len(rows) == 2 and all(np.isfinite(float(r["val_median_deg"])) for r in rows)
    assert card["kind"] == "e2e" and card["onnx_max_abs_diff"] < 1e-4
    assert card["param_stats"]["names"] == list(PARAM_NAMES)
    # torch checkpoint and ONNX give the same estimate for 1 and 16 frames
    from estimator.checkpoints import TorchE2ENet
    from estimator.core.e2e import OnnxE2ENet

    onnx, pt = OnnxE2ENet(out / "model.onnx"), TorchE2ENet(out / "best.pt")
    rng = np.random.default_rng(1)
    for k in (1, 16):
        x = rng.random((k * card["crops_per_frame"], 3, 32, 32), dtype=np.float32)
        pe = rng.random((len(x), card["width"]), dtype=np.float32)
        assert np.abs(onnx.predict(x, pe) - pt.predict(x, pe)).max() < 1e-4


def test_resume_continues_and_bad_config_is_refused(panos, tmp_path):
    cfg = replace(load_train_config(preset="tiny"), epochs=2, steps_per_epoch=2)
    train(replace(cfg, max_minutes=1e-9), [panos], tmp_path / "r", progress=False, log=lambda m: None)
    assert len(list(csv.DictReader(open(tmp_path / "r/log.csv")))) == 1
    train(cfg, [panos], tmp_path / "r", resume=True, progress=False, log=lambda m: None)
    assert len(list(csv.DictReader(open(tmp_path / "r/log.csv")))) == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text("posenc: learned\n")
    with pytest.raises(InputError, match="posenc"):
        load_train_config(bad)
    bad.write_text("frames: 40\n")
    with pytest.raises(InputError, match="frames"):
        load_train_config(bad)
    bad.write_text("sun_loss: l2\n")
    with pytest.raises(InputError, match="sun_loss must be one of eq4.4, decoupled"):
        load_train_config(bad)


def test_decoupled_sun_loss_trains_stops_on_its_loss_and_says_so(panos, tmp_path):
    cfg = replace(load_train_config(preset="tiny"), epochs=2, steps_per_epoch=3, sun_loss="decoupled")
    card = train(cfg, [panos], tmp_path / "r", progress=False, log=lambda m: None)
    rows = list(csv.DictReader(open(tmp_path / "r/log.csv")))
    best = min(rows, key=lambda r: float(r["val_loss"]))
    assert card["sun_loss"] == "decoupled" and card["val_score"] == pytest.approx(float(best["val_loss"]), rel=1e-3)
    assert card["val_median_deg"] == pytest.approx(float(best["val_median_deg"]), rel=1e-3)


def test_estimate_e2e_fills_the_sky_block(run, tmp_path):
    out, card = run
    folder, sun = sequence(tmp_path / "seq", frames=4)
    res_path = tmp_path / "r.json"
    p = subprocess.run([sys.executable, "-m", "estimator.cli", "estimate", str(folder), "--poses",
                        str(folder / "poses.json"), "--method", "e2e", "--model", str(out / "model.onnx"), "--json",
                        str(res_path)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    r = json.loads(res_path.read_text())
    assert r["method"] == "e2e" and len(r["frames"]) == card["frames"] == 2  # the trained count, spread out
    assert [f["image"] for f in r["frames"]] == ["frame_00.png", "frame_03.png"]
    assert set(r["sky"]) == {"turbidity", "w_sun", "w_sky", "beta", "kappa"} and len(r["sky"]["w_sun"]) == 3
    assert abs(np.linalg.norm(r["sun_world"]) - 1) < 1e-6
    # auto picks the method from the model's card
    p = subprocess.run([sys.executable, "-m", "estimator.cli", "estimate", str(folder), "--poses",
                        str(folder / "poses.json"), "--model", str(out / "best.pt")], capture_output=True, text=True)
    assert p.returncode == 0 and "(e2e," in p.stdout, p.stderr
    # a four-stage model is refused by --method e2e
    from estimator.core.inference import DEFAULT_MODEL

    p = subprocess.run([sys.executable, "-m", "estimator.cli", "estimate", str(folder), "--method", "e2e", "--model",
                        str(DEFAULT_MODEL)], capture_output=True, text=True)
    assert p.returncode != 0 and "end-to-end" in p.stderr


def test_more_passes_average_the_tokens_of_fresh_crop_draws(run, tmp_path):
    """benchmarks/e2e_passes.py measures whether it helps; here: the first pass is the one-pass estimate and
    the answer is the mean of every pass's tokens."""
    from estimator.core.e2e import estimate_sequence_e2e, load_e2e_model
    from estimator.footage import load_footage

    out, _ = run
    folder, _ = sequence(tmp_path / "seq", frames=4)
    model = load_e2e_model(out / "model.onnx")
    fo = load_footage(folder, folder / "poses.json", work_width=model.work_width, warn=lambda m: None)
    one, three = estimate_sequence_e2e(fo, model, 5), estimate_sequence_e2e(fo, model, 5, passes=3)
    n = len(one.frames[0].crops_world)
    assert len(three.frames[0].crops_world) == 3 * n
    assert np.allclose(three.frames[0].crops_world[:n], one.frames[0].crops_world)  # same first draw
    assert not np.allclose(three.frames[0].crops_world[n:2 * n], one.frames[0].crops_world)  # fresh crops
    tokens = np.concatenate([f.crops_world for f in one.frames])
    rms = float(np.sqrt(np.mean(angular_error_deg(tokens, one.sun_world[None]) ** 2)))
    assert one.token_std_deg == pytest.approx(rms, rel=1e-6) and one.token_std_deg > 0.01  # its definition
    with pytest.raises(InputError, match="passes"):
        estimate_sequence_e2e(fo, model, 5, passes=0)


def test_a_mirrored_view_sees_the_reflected_world():
    """Pixel (v, u) of a frame sees direction d; pixel (v, w - 1 - u) of its mirrored view sees M d."""
    from estimator.core.cues import frame_directions
    from estimator.core.e2e import MIRROR, mirrored_view

    R = camera_pose(37.0, 12.0, 4.0)
    img = np.random.default_rng(0).integers(0, 255, (12, 20, 3), dtype=np.uint8)
    (flipped,), (R_m,) = mirrored_view([img], [R])
    assert np.array_equal(flipped[:, ::-1], img)
    d, d_m = frame_directions((12, 20), 60.0, R), frame_directions((12, 20), 60.0, R_m)
    assert np.allclose(d_m[:, ::-1], d @ MIRROR.T, atol=1e-12)
    assert np.allclose(R_m.T @ R_m, np.eye(3)) and np.linalg.det(R_m) == pytest.approx(1.0)


def test_the_mirrored_pass_adds_the_reflected_answer_of_the_mirrored_footage(run, tmp_path):
    """With ``mirror`` each pass also reads the mirrored footage; its tokens, reflected back to the world, are
    the network's own world tokens on the mirrored view times M, and the answer is the mean of every token."""
    from estimator.core.e2e import (MIRROR, estimate_sequence_e2e, frame_indices, load_e2e_model, mirrored_view,
                                    tokens_for_frames)
    from estimator.footage import load_footage

    out, _ = run
    folder, _ = sequence(tmp_path / "seq", frames=4)
    model = load_e2e_model(out / "model.onnx")
    fo = load_footage(folder, folder / "poses.json", work_width=model.work_width, warn=lambda m: None)
    plain, both = estimate_sequence_e2e(fo, model, 5, mirror=False), estimate_sequence_e2e(fo, model, 5)
    n = len(plain.frames[0].crops_world)
    assert len(both.frames[0].crops_world) == 2 * n
    assert np.allclose(both.frames[0].crops_world[:n], plain.frames[0].crops_world)  # the same first draw
    rng = np.random.default_rng(5)  # the same draws: the plain view's crops, then the mirrored view's
    args = (model.crops_per_frame, model.input_size, model.width, rng, model.posenc, model.alpha)
    idx = frame_indices(len(fo.frames), model.frames)  # the frames the estimate reads
    frames, poses, hfovs = [fo.frames[i] for i in idx], [fo.poses[i] for i in idx], [fo.hfovs[i] for i in idx]
    tok_p = tokens_for_frames(frames, poses, hfovs, *args)
    frames_m, poses_m = mirrored_view(frames, poses)
    tok_m = tokens_for_frames(frames_m, poses_m, hfovs, *args)
    out_p, out_m = model.predict(tok_p.crops, tok_p.posenc), model.predict(tok_m.crops, tok_m.posenc)
    world_p = np.einsum("tij,tj->ti", tok_p.R_world_from_camera, out_p[:, :3])
    world_m = np.einsum("tij,tj->ti", tok_m.R_world_from_camera, out_m[:, :3]) @ MIRROR.T  # reflected back
    unit_m = world_m / np.linalg.norm(world_m, axis=1, keepdims=True)
    assert np.allclose(both.frames[0].crops_world[n:], unit_m[tok_m.frame == 0], atol=1e-5)
    mean = np.concatenate([world_p, world_m]).mean(axis=0)
    assert np.allclose(both.sun_world, mean / np.linalg.norm(mean), atol=1e-6)
    assert not np.allclose(both.sun_world, plain.sun_world, atol=1e-3)  # the mirrored view moved the answer


def test_eval_e2e_reports_spread_rmse_and_sky_pictures(run, panos, tmp_path):
    from estimator.evaluate import evaluate_sequences

    out, _ = run
    rep = evaluate_sequences([panos], out / "model.onnx", tmp_path / "ev", seed=0, progress=False,
                             panorama_every=4, method="e2e")
    assert len(rep["sequences"]) == 3
    assert set(rep["sky_rmse"]["normalised"]) == {"w_sun", "w_sky", "beta", "kappa", "turbidity"}
    rows = rep["sequences"]
    # the report's spread is the mean of the sequences' (Fig. 4.13), each the RMS angle of the tokens about the
    # sequence's answer: positive for a network whose tokens differ, far below the 90-odd deg of random tokens
    assert rep["token_std_deg"] == pytest.approx(np.mean([r["token_std_deg"] for r in rows]))
    assert rep["four_stage_crop_std_deg"] == pytest.approx(np.mean([r["four_stage_crop_std_deg"] for r in rows]))
    assert all(0.01 < r["token_std_deg"] < 90 and 0.01 < r["four_stage_crop_std_deg"] < 90 for r in rows), rows
    assert "e2e sequence" in rep["stats"] and "four-stage sequence" in rep["stats"]
    for f in ("report.json", "report.txt", "cumulative_error.png", "sky_hemispheres.png"):
        assert (tmp_path / "ev" / f).is_file(), f
    assert not list((tmp_path / "ev").glob(".*")) and str(tmp_path / "ev" / "report.json") in rep["text"]


def test_an_eval_that_fails_while_writing_leaves_the_previous_report_whole(run, panos, tmp_path, monkeypatch):
    """The report's files land together: a failure in its last plot leaves the earlier report and plots as they
    were, untouched (before: a new sky_hemispheres.png, written first, beside the old report), and no staged
    file behind."""
    from estimator import evaluate

    out, _ = run
    ev = tmp_path / "ev"
    evaluate.evaluate_sequences([panos], out / "model.onnx", ev, seed=0, progress=False, panorama_every=4,
                                method="e2e")
    def state():
        return {f.name: (f.read_bytes(), f.stat().st_ino, f.stat().st_mtime_ns) for f in ev.iterdir()}

    before = state()

    def broken(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(evaluate, "plot_cumulative", broken)
    with pytest.raises(RuntimeError, match="disk full"):
        evaluate.evaluate_sequences([panos], out / "model.onnx", ev, seed=1, progress=False, panorama_every=4,
                                    method="e2e")
    assert state() == before


def test_hemisphere_render_puts_the_sun_where_it_is():
    from estimator.core.sky import LMParams, hemisphere_directions, render_lm_hemisphere

    d, inside = hemisphere_directions(65)
    assert np.allclose(d[32, 32], [0, 0, 1], atol=0.05)  # zenith at the centre
    assert d[32, 64][0] > 0.99  # east on the right
    assert d[0, 32][1] > 0.99  # north up
    img = render_lm_hemisphere(129, LMParams(40.0, 90.0, 3.0))
    y, x = np.unravel_index(np.argmax(img.sum(-1)), img.shape[:2])
    assert angular_error_deg(hemisphere_directions(129)[0][y, x], sun_vector(40, 90)) < 2.0
    assert not img[~hemisphere_directions(129)[1]].any()


def test_token_loss_sees_spread_that_the_mean_hides():
    sun = torch.tensor([[0.0, 0.0, 1.0]])
    p = torch.zeros(1, 9)
    has = torch.tensor([True])
    tokens = torch.tensor([[[0.6, 0.0, 0.8], [-0.6, 0.0, 0.8]]])  # mean points straight at the sun
    mean = tokens.mean(dim=1) / tokens.mean(dim=1).norm()
    t = light_losses(mean, p, sun, p, has, True, tokens, 0.5)
    assert float(t["sun"]) < 1e-6 and float(t["token"]) > 0.15
    assert abs(float(t["total"]) - 0.5 * float(t["token"])) < 1e-6
    assert "token" not in light_losses(mean, p, sun, p, has, True, tokens, 0.0)


def test_panning_sequences_stay_within_their_arc(tmp_path):
    from synthetic import panorama

    from estimator.core.geometry import camera_yaw_deg
    from estimator.panoseq import cut_sequence

    pano = panorama(64, 30, 100)
    for seed in range(3):
        _, poses, _ = cut_sequence(pano, np.random.default_rng(seed), 6, (16, 12), yaw_span_deg=(10, 40))
        yaws = np.unwrap(np.radians([camera_yaw_deg(R) for R in poses]))
        assert np.degrees(yaws.max() - yaws.min()) <= 40 + 1e-6
    bad = tmp_path / "bad.yaml"
    bad.write_text("yaw_span_deg: [50, 10]\n")
    with pytest.raises(InputError, match="yaw_span_deg"):
        load_train_config(bad)


def test_training_cuts_locked_off_plates_at_their_share(tmp_path):
    from dataclasses import replace

    from synthetic import panorama

    from estimator.core.geometry import sun_vector
    from estimator.train_e2e import SeqSource, TrainE2EConfig, make_sequence

    pano = panorama(64, 30, 100).astype(np.float16)
    src = SeqSource("panorama", tmp_path / "p.exr", sun_vector(30.0, 100.0), None, pixels=pano)
    cfg = replace(TrainE2EConfig(), frames=4, crops_per_frame=2, work_width=96, static_share=1.0)
    _, _, R = make_sequence(src, cfg, np.random.default_rng(0), 64, 16)
    assert all(np.allclose(r, R[0]) for r in R)  # one view, repeated
    _, _, R = make_sequence(src, replace(cfg, static_share=0.0), np.random.default_rng(0), 64, 16)
    assert not all(np.allclose(r, R[0]) for r in R)
    bad = tmp_path / "bad.yaml"
    bad.write_text("static_share: 1.5\n")
    with pytest.raises(InputError, match="static_share"):
        load_train_config(bad)


def _shifted_run(src, dst, delta=0.01, card_change=None):
    """A copy of training run ``src`` whose weights are all shifted by ``delta`` (a second soup member)."""
    import shutil

    shutil.copytree(src, dst)
    ck = torch.load(dst / "best.pt", map_location="cpu", weights_only=False)
    ck["model"] = {k: v + delta if v.is_floating_point() else v for k, v in ck["model"].items()}
    if card_change:
        ck["card"] = {**ck["card"], **card_change}
    torch.save(ck, dst / "best.pt")
    return dst


def test_soup_averages_the_runs_weights_and_exports_a_model(run, tmp_path):
    from estimator.checkpoints import TorchE2ENet
    from estimator.core.e2e import load_e2e_model
    from estimator.core.errors import ModelError
    from estimator.soup import make_soup

    out, _ = run
    other = _shifted_run(out, tmp_path / "other")
    card = make_soup([out, other], tmp_path / "soup", log=lambda m: None)
    a = torch.load(out / "best.pt", map_location="cpu", weights_only=False)["model"]
    soup = torch.load(tmp_path / "soup" / "best.pt", map_location="cpu", weights_only=False)["model"]
    for k, v in a.items():
        want = v + 0.005 if v.is_floating_point() else v
        assert torch.allclose(soup[k], want, atol=1e-6), k
    assert [m["run"] for m in card["soup"]["members"]] == [str(out), str(other)] and card["onnx_max_abs_diff"] < 1e-4
    onnx, torch_net = load_e2e_model(tmp_path / "soup" / "model.onnx"), TorchE2ENet(tmp_path / "soup" / "best.pt")
    rng = np.random.default_rng(0)
    crops = rng.random((8, 3, onnx.input_size, onnx.input_size), dtype=np.float32)
    pe = rng.random((8, onnx.width), dtype=np.float32)
    assert np.abs(onnx.predict(crops, pe) - torch_net.predict(crops, pe)).max() < 1e-4
    # refused in one line, and nothing written: one run, or runs whose outputs mean different things
    with pytest.raises(InputError, match="at least two"):
        make_soup([out], tmp_path / "none")
    odd = _shifted_run(out, tmp_path / "odd", card_change={"param_stats": {"mean": [0.0], "std": [1.0]}})
    with pytest.raises(ModelError, match="param_stats"):
        make_soup([out, odd], tmp_path / "none")
    assert not (tmp_path / "none").exists()
    p = subprocess.run([sys.executable, "-m", "estimator.cli", "train", "soup", str(out), str(tmp_path / "missing"),
                        "--out", str(tmp_path / "none")], capture_output=True, text=True)
    assert p.returncode != 0 and "no best.pt" in p.stderr and len(p.stderr.strip().splitlines()) == 1
