"""``sunlit estimate`` end to end on small real footage, and its bad-input paths (tier 3).

Most runs go through the command line's ``main`` in this process (the parser, the checks, the output files
and the messages, without paying Python's start-up per run); one test runs the installed-style
``python -m estimator.cli`` as a user does."""

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from synthetic import sequence

from estimator.core.geometry import angular_error_deg

CLI = [sys.executable, "-m", "estimator.cli", "estimate"]
FOOTAGE = Path(__file__).with_name("data") / "footage" / "seq_000000"  # a validation-recipe render, seed 90000
# the shipped default's error on FOOTAGE at the commit that shipped the fusion card (tests/test_accuracy.py):
# 23.4 deg until the e2e network read the footage in a mirror too (2026-12-19), 41.9 since (test_accuracy.py
# says why). The naive rule is 50.1 deg off; the sun overhead 27.9, better than the default on this one sequence.
DEFAULT_ERROR_DEG, MARGIN_DEG = 41.9, 3.0
# FOOTAGE's first frame alone, unposed: 40.5 deg off at that commit, 48.2 since the fusion is calibrated per
# camera kind (which lowered the median of 48 validation plates from 30.4 to 21.4 deg and of the test plates to
# 19.5: one plate is one draw), 53.1 since the calibration of the 376-piece pool with the cast shadows (its
# cues fire the same; the sky's calibrated width moved), 48.2 since the 720-piece pool's and the 504-piece
# one's, 40.1 since the 680-piece pool's and the e2e network's mirrored pass (2026-12-19). Worse than posed
# footage (and than "straight up in the camera", 27.9 deg off):
# one view of a sky with no sun in it says little. A frame error (the answer left in the level frame the cues
# use) would put it about 90 deg off.
STATIC_BOUND_DEG = 40.1 + 5.0
# `sunlit demo` (seed 7): the truth 44.6 deg high, the default 20.4 deg off when the sun range was set; the sun
# overhead would be 45.4 deg off. A fresh render differs within Cycles' noise, hence the wider margin.
DEMO_ERROR_DEG, DEMO_MARGIN_DEG = 20.4, 10.0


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
    """``sunlit estimate ARGS`` through :func:`estimator.cli.main`: (returncode, stdout, stderr)."""
    from estimator.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["estimate", *[str(a) for a in args]])
    return SimpleNamespace(returncode=code, stdout=out.getvalue(), stderr=err.getvalue())


def _truth(poses_file: Path) -> np.ndarray:
    return np.asarray(json.loads(poses_file.read_text())["sun_world"])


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


@pytest.mark.slow  # five estimates end to end, a video among them (3.4 s of the fast tier's 60)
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
    # the clip jumps 20 deg between frames of a featureless sky: it cannot be registered (refused in one line,
    # tests/test_registration.py), so the static camera is asked for
    r = run([video, "--hfov", 60, "--model", tiny_model, "--json", tmp_path / "v.json", "--max-frames", 5,
             "--assume-static"])
    assert r.returncode == 0, r.stderr
    res = json.loads((tmp_path / "v.json").read_text())
    assert len(res["frames"]) == 5 and res["pose_source"] == "static (assumed)"


def test_the_default_finds_the_known_sun_of_committed_footage(tmp_path):
    """The command a user runs, as a user runs it, on footage whose sun is known: the shipped default must
    land within its recorded error (plus a margin), which the naive rule does not."""
    poses = FOOTAGE / "poses.json"
    cmd = CLI + [str(FOOTAGE), "--poses", str(poses), "--json", str(tmp_path / "d.json"), "--plot", str(tmp_path / "d.png")]
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    js = json.loads((tmp_path / "d.json").read_text())
    from estimator.core.fusion import plan_method
    from estimator.evaluate import naive_rule
    from estimator.footage import load_footage

    network, fused = plan_method("auto")  # what the shipped fusion card names as the default
    assert js["method"] == ("fused" if fused else network)
    assert js["model"].startswith("e2e" if network == "e2e" else "sunnet")
    truth = _truth(poses)
    err = float(angular_error_deg(js["sun_world"], truth))
    bound = DEFAULT_ERROR_DEG + MARGIN_DEG
    assert err <= bound, err
    fo = load_footage(FOOTAGE, poses, warn=lambda m: None)
    # the bound tells the tool from the naive guess (the sun overhead, 27.9 deg off, is within it since 2026-12-19)
    assert float(angular_error_deg(naive_rule(fo.frames, fo.poses, fo.hfovs), truth)) > bound
    assert f"elevation {js['elevation_deg']:.1f} deg" in r.stdout
    if fused:
        assert 0 <= js["confidence"] <= 1 and isinstance(js["uncertain"], bool)
        assert set(js["cues"]) == {"network", "visible_sun", "glare", "sky", "cast_shadows"}
        assert js["network_method"] == network and "confidence" in r.stdout
    assert (tmp_path / "d.png").read_bytes()[:4] == b"\x89PNG"


def test_fused_estimation_of_unposed_static_footage(tmp_path):
    """No poses: a static camera, the world is the first frame's camera frame, and the cues read the frames as
    if the camera were level (or tilted the least that puts its sky above the horizon). The fused answer must come back in that camera frame, near the known sun seen
    from the first frame's camera (the footage's camera is not level, so the bound is looser)."""
    import shutil

    static = tmp_path / "static"
    static.mkdir()
    first = json.loads((FOOTAGE / "poses.json").read_text())
    for k in range(4):  # the first frame four times: a locked-off camera
        shutil.copy(FOOTAGE / first["frames"][0]["image"], static / f"frame_{k:02d}.png")
    r = run([static, "--hfov", first["hfov_deg"], "--method", "fused", "--json", tmp_path / "s.json"])
    assert r.returncode == 0, r.stderr
    assert "static" in r.stderr and "first frame's camera frame" in r.stdout
    js = json.loads((tmp_path / "s.json").read_text())
    # the side in words agrees with the azimuth (once "-179.7 deg right" beside "azimuth 180.3")
    side = "right of" if js["azimuth_deg"] < 180 else "left of"
    gap = min(js["azimuth_deg"], 360 - js["azimuth_deg"])
    assert f"{gap:.1f} deg {side} the first frame's view direction" in r.stdout, r.stdout
    assert js["method"] == "fused" and set(js["cues"]) == {"network", "visible_sun", "glare", "sky", "cast_shadows"}
    R0 = np.asarray(first["frames"][0]["R_world_from_camera"])
    truth_camera = R0.T @ _truth(FOOTAGE / "poses.json")
    err = float(angular_error_deg(js["sun_world"], truth_camera))
    assert err < STATIC_BOUND_DEG, err
    assert float(angular_error_deg(js["sun_world"], R0.T @ np.array([0.0, 0.0, 1.0]))) > 5.0  # not the zenith
    for f in js["frames"]:  # static: every frame's world is its camera
        assert angular_error_deg(f["sun_camera"], f["sun_world"]) < 1e-6



def test_a_plate_pitched_up_at_a_high_sun_is_read_leaning_and_its_disc_found(tmp_path):
    """A locked-off plate without poses pitched 40 deg up at a sun 35 deg high (sky down to its bottom edge):
    the command reads it leaning as little as its sky requires, says by how much, and the sun's small disc
    gives the answer in the first frame's camera frame."""
    import imageio.v3 as iio
    from test_cues import _sun_frame

    img, R, truth = _sun_frame(35.0, 30.0, 30.0, 40.0, bloom=0.005)
    plate = tmp_path / "plate"
    plate.mkdir()
    for k in range(3):
        iio.imwrite(plate / f"frame_{k:02d}.png", img)
    r = run([plate, "--hfov", "60", "--method", "fused", "--json", tmp_path / "p.json"])
    assert r.returncode == 0, r.stderr
    js = json.loads((tmp_path / "p.json").read_text())
    assert 20.0 <= js["assumed_tilt_deg"] <= 41.0 and "assumed_tilt_deg" in js["elevation_reference"]
    assert f"leans {js['assumed_tilt_deg']:.0f} deg from level" in r.stdout
    assert js["cues"]["visible_sun"]["fired"]
    assert angular_error_deg(js["sun_world"], R.T @ truth) < 2.0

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
    elevation = float(np.degrees(np.arcsin(truth[2])))
    assert 15.0 <= elevation <= 50.0, elevation  # a sun whose azimuth means something
    assert js["error_deg"] <= DEMO_ERROR_DEG + DEMO_MARGIN_DEG, js["error_deg"]
    assert js["error_deg"] < 90.0 - elevation  # better than the sun straight overhead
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
    _bad([small, "--hfov", 60, "--model", tiny_model], "s.png: 20x12 pixels is too small to read", tmp_path)
    Image.new("RGB", (2000, 8)).save(small / "strip.png")  # the working width makes it 160x1
    _bad([small / "strip.png", "--hfov", 60, "--model", tiny_model], "2000x8 pixels is too thin", tmp_path)
    # a newline in a file name does not split a warning or the error over lines
    (small / "two\nlines.png").write_bytes(b"not an image")
    for target in (small, small / "two\nlines.png"):
        r = run([target, "--hfov", 60, "--model", tiny_model])
        assert r.returncode == 2 and "two\\nlines.png: unreadable image" in r.stderr, r.stderr
        lines = r.stderr.splitlines()
        assert all(line.startswith(("warning:", "sunlit estimate: error:")) for line in lines), r.stderr
    assert lines == [x for x in lines if x.startswith("sunlit estimate: error: two\\nlines.png")]  # said once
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


class _RunsCode:
    """A pickle that would create a file when unpickled (what an untrusted .pt can do)."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_a_checkpoint_that_would_run_code_is_refused_not_run(seq, tmp_path):
    import torch

    folder, _ = seq
    marker = tmp_path / "ran.txt"
    evil = tmp_path / "evil.pt"
    torch.save({"model": {}, "model_config": "tiny", "card": {"kind": "e2e"}, "x": _RunsCode(marker)}, evil)
    _bad([folder, "--poses", folder / "poses.json", "--model", evil], "tensors and plain data only", tmp_path)
    assert not marker.exists()  # refused before anything in it ran


def test_registration_and_the_estimate_import_only_what_they_run():
    """Building the whole parser imports no command's module (nor numpy); the default estimate imports
    neither scipy.ndimage, datagen, yaml, torch nor the training code (its start-up is most of its time).
    Each in a fresh interpreter."""

    def modules(code: str) -> set[str]:
        r = subprocess.run([sys.executable, "-c", f"import sys\n{code}\nprint(' '.join(sys.modules))"],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        return set(r.stdout.splitlines()[-1].split())

    registered = modules("from estimator.cli import build_parser\nbuild_parser()")
    heavy = {"numpy", "scipy", "torch", "yaml", "datagen.config", "datagen.render", "estimator.training",
             "estimator.core.inference", "intrinsic.train", "blender_addon.build"}
    assert "datagen.cli" in registered and not heavy & registered, heavy & registered
    ran = modules(f"from estimator.cli import main\nmain(['estimate', {str(FOOTAGE)!r}, '--poses', "
                  f"{str(FOOTAGE / 'poses.json')!r}])")
    assert "numpy" in ran and "onnxruntime" in ran  # it did run
    unused = {"scipy.ndimage", "scipy.spatial", "torch", "yaml", "datagen", "estimator.training", "sklearn",
              "matplotlib", "importlib.metadata"}
    assert not unused & ran, unused & ran
