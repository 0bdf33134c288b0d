"""``sunlit estimate`` end to end on small real footage, and its bad-input paths (tier 3)."""

import json
import subprocess
import sys

import numpy as np
import pytest
from synthetic import sequence

from estimator.core.geometry import angular_error_deg

CLI = [sys.executable, "-m", "estimator.cli", "estimate"]


@pytest.fixture(scope="module")
def tiny_model(tmp_path_factory):
    import torch

    from estimator.checkpoints import export_onnx
    from estimator.models import build_sunnet

    d = tmp_path_factory.mktemp("model")
    torch.manual_seed(0)
    path = export_onnx(build_sunnet("tiny"), d / "tiny.onnx", 32)
    (d / "tiny.json").write_text(json.dumps({"name": "tiny-untrained", "input_size": 32, "work_width": 96}))
    return path


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    return sequence(tmp_path_factory.mktemp("seq") / "s")


def run(args):
    return subprocess.run(CLI + [str(a) for a in args], capture_output=True, text=True)


def test_estimate_with_poses_writes_contract_json(seq, tiny_model, tmp_path):
    folder, _ = seq
    out = tmp_path / "r.json"
    r = run([folder, "--poses", folder / "poses.json", "--model", tiny_model, "--json", out, "--crops", 8])
    assert r.returncode == 0, r.stderr
    js = json.loads(out.read_text())
    for key in ("sun_world", "elevation_deg", "azimuth_deg", "spread_deg", "method", "model", "frames"):
        assert key in js
    assert js["method"] == "four-stage" and len(js["frames"]) == 4
    assert np.linalg.norm(js["sun_world"]) == pytest.approx(1.0)
    poses = json.loads((folder / "poses.json").read_text())
    for fr, p in zip(js["frames"], poses["frames"]):  # calibration: sun_world = R sun_camera
        R = np.asarray(p["R_world_from_camera"])
        assert angular_error_deg(R @ fr["sun_camera"], fr["sun_world"]) < 1e-6
    again = tmp_path / "r2.json"
    run([folder, "--poses", folder / "poses.json", "--model", tiny_model, "--json", again, "--crops", 8])
    assert json.loads(again.read_text()) == js  # deterministic for a seed


def test_static_camera_single_image_and_video(seq, tiny_model, tmp_path):
    folder, _ = seq
    r = run([folder, "--hfov", 60, "--model", tiny_model, "--crops", 4])
    assert r.returncode == 0 and "static" in r.stderr
    r = run([folder / "frame_00.png", "--hfov", 60, "--model", tiny_model, "--json", tmp_path / "one.json"])
    assert r.returncode == 0 and len(json.loads((tmp_path / "one.json").read_text())["frames"]) == 1
    import imageio.v3 as iio
    from PIL import Image

    frames = np.stack([np.asarray(Image.open(folder / f"frame_{k:02d}.png")) for k in range(4)] * 3)
    video = tmp_path / "clip.mp4"
    iio.imwrite(video, frames, fps=4, plugin="FFMPEG", macro_block_size=8)
    # the clip jumps 20 deg between frames of a featureless sky: it cannot be registered, and says so
    r = run([video, "--hfov", 60, "--model", tiny_model, "--json", tmp_path / "v.json", "--max-frames", 5])
    assert r.returncode == 2 and "cannot be registered" in r.stderr and "--assume-static" in r.stderr
    r = run([video, "--hfov", 60, "--model", tiny_model, "--json", tmp_path / "v.json", "--max-frames", 5,
             "--assume-static"])
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "v.json").read_text())
    assert len(res["frames"]) == 5 and res["pose_source"] == "static (assumed)"


def test_shipped_model_is_the_default_and_plots(seq, tmp_path):
    folder, truth = seq
    r = run([folder, "--poses", folder / "poses.json", "--json", tmp_path / "d.json", "--plot", tmp_path / "d.png"])
    assert r.returncode == 0, r.stderr
    js = json.loads((tmp_path / "d.json").read_text())
    from estimator.core.fusion import plan_method

    network, fused = plan_method("auto")  # what the shipped cards make the default
    assert js["method"] == ("fused" if fused else network)
    assert js["model"].startswith("e2e" if network == "e2e" else "sunnet")
    if fused:
        assert 0 <= js["confidence"] <= 1 and isinstance(js["uncertain"], bool)
        assert set(js["cues"]) == {"network", "visible_sun", "glare", "sky"}
        assert js["network_method"] == network and "confidence" in r.stdout
    assert (tmp_path / "d.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_demo_runs_on_defaults(tmp_path):
    """The README's main job: render a sequence, estimate, print estimate/truth/error, write the picture."""
    r = subprocess.run([sys.executable, "-m", "estimator.cli", "demo", "--out", str(tmp_path / "demo")],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    for word in ("estimate", "truth", "error", "estimate.png"):
        assert word in r.stdout
    js = json.loads((tmp_path / "demo/estimate.json").read_text())
    truth, est = np.asarray(js["truth_sun_world"]), np.asarray(js["sun_world"])
    assert abs(js["error_deg"] - float(angular_error_deg(est, truth))) < 1e-6 and len(js["frames"]) == 8
    assert (tmp_path / "demo/estimate.png").stat().st_size > 10_000


def _bad(args, match, tmp_path):
    out = tmp_path / "never.json"
    r = run(list(args) + ["--json", out])
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert match in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert not out.exists() and not list(tmp_path.glob(".tmp-*"))


def test_bad_inputs(seq, tiny_model, tmp_path):
    folder, _ = seq
    empty = tmp_path / "empty"
    empty.mkdir()
    _bad([empty, "--hfov", 60, "--model", tiny_model], "holds nothing", tmp_path)
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("hello")
    _bad([junk, "--hfov", 60, "--model", tiny_model], "non-image", tmp_path)
    _bad([folder, "--model", tiny_model], "missing hfov_deg", tmp_path)
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "a.png").write_bytes((folder / "frame_00.png").read_bytes()[:200])
    (broken / "b.jpg").write_bytes(b"\xff\xd8\xff\xe0garbage")
    _bad([broken, "--hfov", 60, "--model", tiny_model], "no frame could be read", tmp_path)
    small = tmp_path / "small"
    small.mkdir()
    from PIL import Image

    Image.new("RGB", (20, 12)).save(small / "s.png")
    _bad([small, "--hfov", 60, "--model", tiny_model], "smaller than a crop", tmp_path)
    poses = json.loads((folder / "poses.json").read_text())
    for name, edit, match in (
        ("mismatch", lambda p: p["frames"].append({"image": "frame_99.png", "R_world_from_camera": np.eye(3).tolist()}),
         "does not match"),
        ("scaled", lambda p: p["frames"][0].update(R_world_from_camera=(2 * np.eye(3)).tolist()), "orthonormal"),
        ("nan", lambda p: p["frames"][1].update(R_world_from_camera=[[float("nan")] * 3] * 3), "NaN"),
        ("nohfov", lambda p: p.pop("hfov_deg"), "missing hfov_deg"),
    ):
        p = json.loads(json.dumps(poses))
        edit(p)
        path = folder / f"poses_{name}.json"
        path.write_text(json.dumps(p))
        _bad([folder, "--poses", path, "--model", tiny_model], match, tmp_path)
    bad_model = tmp_path / "bad.onnx"
    bad_model.write_bytes(b"nope")
    _bad([folder, "--poses", folder / "poses.json", "--model", bad_model], "not a valid ONNX", tmp_path)


def test_unreadable_frame_is_skipped_and_named(seq, tiny_model, tmp_path):
    folder, _ = seq
    import shutil

    mixed = tmp_path / "mixed"
    shutil.copytree(folder, mixed)
    (mixed / "frame_02.png").write_bytes((folder / "frame_02.png").read_bytes()[:300])
    out = tmp_path / "m.json"
    r = run([mixed, "--hfov", 60, "--model", tiny_model, "--json", out])
    assert r.returncode == 0 and "frame_02.png" in r.stderr
    js = json.loads(out.read_text())
    assert len(js["frames"]) == 3 and js["skipped"][0]["image"] == "frame_02.png"
