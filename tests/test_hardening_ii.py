"""Hardening II (issue #32), tier 3 on real files: no output lands on an input, every refusal is one line in
words, pose files are checked as data, options are honoured or refused, bounds carry their limit, a failed
command leaves nothing that blocks its retry, Ctrl-C is exit 130 with one line, skies below the horizon are
refused, and new EXR files get the umask's mode."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from synthetic import sequence

ROOT = Path(__file__).resolve().parents[1]
ASSETS = ROOT / "estimator/assets"


def sunlit(*args, env=None, cwd=None):
    """In this process (tests/cli_runner.py), or a subprocess where an environment or a folder is given."""
    from cli_runner import run_cli

    return run_cli(args, env=env, cwd=cwd)


def one_line(r, *words, code=2):
    """The refusal: exit ``code``, one line on stderr (warnings aside), no traceback, holding ``words``."""
    assert r.returncode == code, (r.returncode, r.stdout[-500:], r.stderr[-2000:])
    lines = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("warning")]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "unexpected" not in lines[0], lines[0]
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


@pytest.fixture(scope="module")
def shot(tmp_path_factory):
    root, _ = sequence(tmp_path_factory.mktemp("h2") / "shot", frames=4, el=30.0, az=100.0)
    return root


@pytest.fixture
def copy(shot, tmp_path):
    dst = tmp_path / "shot"
    shutil.copytree(shot, dst)
    return dst


def _poses(folder):
    return json.loads((folder / "poses.json").read_text())


def _write_poses(folder, data):
    (folder / "poses.json").write_text(json.dumps(data))


# ------------------------------------------------------------------ outputs never land on inputs


def test_estimate_outputs_never_land_on_an_input_or_each_other(copy, tmp_path):
    frame = copy / "frame_00.png"
    before = {p.name: p.read_bytes() for p in copy.iterdir()}
    base = [copy, "--poses", copy / "poses.json", "--method", "four-stage"]
    one_line(sunlit("estimate", *base, "--json", frame), "--json", "frame_00.png", "input")
    one_line(sunlit("estimate", *base, "--plot", copy / "frame_02.png"), "--plot", "input")
    one_line(sunlit("estimate", *base, "--json", copy / "poses.json"), "--json", "--poses")
    one_line(sunlit("estimate", frame, "--hfov", "60", "--json", frame), "--json", "PATH")
    link = tmp_path / "link.png"
    link.symlink_to(copy / "frame_01.png")
    one_line(sunlit("estimate", *base, "--plot", link), "--plot", "input")
    hard = tmp_path / "hard.png"
    os.link(copy / "frame_03.png", hard)
    one_line(sunlit("estimate", *base, "--plot", hard), "--plot", "input")
    one_line(sunlit("estimate", *base, "--json", tmp_path / "x.png", "--plot", tmp_path / "x.png"),
             "--plot", "also the output of --json")
    card = tmp_path / "sunnet.json"  # a model's card is an input too
    shutil.copy(ASSETS / "sunnet-compact.onnx", tmp_path / "sunnet.onnx")
    shutil.copy(ASSETS / "sunnet-compact.json", card)
    card_bytes = card.read_bytes()
    one_line(sunlit("estimate", *base, "--model", tmp_path / "sunnet.onnx", "--json", card), "--json", "--model card")
    assert card.read_bytes() == card_bytes
    assert {p.name: p.read_bytes() for p in copy.iterdir()} == before
    assert not (tmp_path / "x.png").exists()


def test_decompose_outputs_never_land_on_an_input_or_each_other(shot, tmp_path):
    a = tmp_path / "a.png"
    shutil.copy(shot / "frame_00.png", a)
    Image.open(a).convert("RGB").save(tmp_path / "a.jpg")
    out = tmp_path / "out"
    one_line(sunlit("decompose", a, tmp_path / "a.jpg", "--out", out), "a.png", "a.jpg", "both write")
    one_line(sunlit("decompose", a, a, "--out", out), "listed twice")
    assert not out.exists() or not any(out.iterdir())
    victim = tmp_path / "a_albedo.png"  # an input named like another input's output
    shutil.copy(a, victim)
    data = victim.read_bytes()
    one_line(sunlit("decompose", a, victim, "--out", tmp_path), "a_albedo.png", "input")
    assert victim.read_bytes() == data


def test_soup_and_train_refuse_an_out_that_is_an_input(tmp_path):
    runs = []
    for k in range(2):
        r = tmp_path / f"run{k}"
        r.mkdir()
        (r / "best.pt").write_bytes(b"weights")
        runs.append(r)
    one_line(sunlit("train", "soup", *runs, "--out", runs[0]), "--out", "run0")
    assert (runs[0] / "best.pt").read_bytes() == b"weights"
    cfg = tmp_path / "run0" / "config.yaml"
    cfg.write_text("epochs: 1\n")
    one_line(sunlit("train", "single", cfg, "--data", tmp_path, "--out", tmp_path / "run0"), "--out", "CONFIG")
    assert cfg.read_text() == "epochs: 1\n"


# ------------------------------------------------------------------ refusals in words


def test_seed_and_bounds_are_refused_while_parsing_with_the_limit(tmp_path):
    missing = tmp_path / "no-such-footage"  # refused before any footage is looked at
    one_line(sunlit("estimate", missing, "--seed", "-1"), "--seed", "-1")
    one_line(sunlit("estimate", missing, "--crops", "100000"), "--crops", "1024")
    one_line(sunlit("estimate", missing, "--max-frames", "0"), "--max-frames")
    one_line(sunlit("render", "--preset", "panorama", "--out", tmp_path / "r", "--seed", "-1"), "--seed")
    assert not (tmp_path / "r").exists()
    one_line(sunlit("sky", "--model", "lm", "--sun-elevation", "30", "--sun-azimuth", "0", "--turbidity", "3",
                    "--width", "10000000", "--out", tmp_path / "s.exr"), "--width", "8192")


@pytest.fixture(scope="module")
def bad_models(tmp_path_factory):
    torch = pytest.importorskip("torch")
    d = tmp_path_factory.mktemp("models")
    torch.save(torch.zeros(3), d / "tensor.pt")
    torch.save({"weights": {}}, d / "noconfig.pt")
    (d / "truncated.onnx").write_bytes((ASSETS / "sunnet-compact.onnx").read_bytes()[:4000])
    return d


def test_model_files_of_the_wrong_kind_are_named(shot, bad_models, tmp_path):
    base = [shot, "--poses", shot / "poses.json"]
    one_line(sunlit("estimate", *base, "--model", bad_models / "tensor.pt"), "saved Tensor")
    one_line(sunlit("estimate", *base, "--model", bad_models / "noconfig.pt"), "without a model configuration")
    one_line(sunlit("estimate", *base, "--model", bad_models), "is a folder")
    one_line(sunlit("estimate", *base, "--model", ROOT / "intrinsic/assets/intrinsic-compact.onnx"),
             "intrinsic-decomposition network")
    one_line(sunlit("estimate", *base, "--method", "four-stage", "--model", ASSETS / "e2e-compact.onnx"),
             "end-to-end")
    one_line(sunlit("estimate", *base, "--poses", shot), "--poses", "is a folder")
    img = shot / "frame_00.png"
    out = tmp_path / "d"
    one_line(sunlit("decompose", img, "--out", out, "--checkpoint", bad_models / "truncated.onnx"),
             "--checkpoint", "not a valid ONNX model")
    one_line(sunlit("decompose", img, "--out", out, "--checkpoint", ASSETS / "sunnet-compact.onnx"),
             "--checkpoint", "four-stage")
    one_line(sunlit("decompose", img, "--out", out, "--checkpoint", bad_models / "tensor.pt"), "saved Tensor")
    one_line(sunlit("decompose", img, "--out", out, "--checkpoint", bad_models), "is a folder")


@pytest.mark.parametrize("recipe, words", [
    ("image: [1, 2, 3]", ["'image'", "mapping"]),
    ("image: {light_bounces: -3}", ["image.light_bounces", ">= 0"]),
    ("sky: {cloud_probability: 7}", ["sky.cloud_probability", "[0, 1]"]),
    ("sky: {cloud_coverage: [0.6, 0.2]}", ["sky.cloud_coverage"]),
    ("image: {width: 100000}", ["image.width", "8192"]),
    ("sun: {behind_cloud_probability: -0.5}", ["sun.behind_cloud_probability"]),
    ("image: {samples: 100000000}", ["image.samples", "65536"]),
    ("scene: {objects: [4, 1000000]}", ["scene.objects", "1000"]),
])
def test_recipe_values_are_checked_in_the_loader(tmp_path, recipe, words):
    from datagen.config import load_config
    from estimator.core.errors import InputError

    cfg = tmp_path / "r.yaml"
    cfg.write_text(recipe + "\n")
    with pytest.raises(InputError) as info:  # in the loader, so nothing is rendered when it would fail
        load_config(cfg)
    for w in words:
        assert w in str(info.value), str(info.value)


def test_a_training_recipe_value_out_of_range_is_named(tmp_path):
    from estimator.core.errors import InputError
    from estimator.train_single import load_train_config

    cfg = tmp_path / "t.yaml"
    cfg.write_text("epochs: -2\n")
    with pytest.raises(InputError, match="epochs"):
        load_train_config(cfg, None)


def test_a_recipe_of_the_wrong_shape_is_one_line(tmp_path):
    cfg = tmp_path / "r.yaml"
    cfg.write_text("image: [1, 2, 3]\n")
    one_line(sunlit("render", cfg, "--out", tmp_path / "ds"), "'image'", "mapping")
    assert not (tmp_path / "ds").exists()  # refused before the dataset folder is made


def test_plot_type_is_refused_before_the_work(shot, tmp_path):
    t0 = time.perf_counter()
    r = sunlit("estimate", shot, "--poses", shot / "poses.json", "--json", tmp_path / "o.json",
               "--plot", tmp_path / "p.xyz")
    one_line(r, "--plot", ".xyz", ".png")
    assert "sun:" not in r.stdout and not (tmp_path / "o.json").exists()
    assert time.perf_counter() - t0 < 60


def test_an_empty_output_path_is_refused_before_the_work(shot, tmp_path):
    """``--json ""`` once wrote nothing and exited 0, and ``decompose --out ""`` wrote into the current folder."""
    base = [shot, "--poses", shot / "poses.json"]
    one_line(sunlit("estimate", *base, "--json", ""), "--json", "empty")
    one_line(sunlit("estimate", *base, "--plot", " "), "--plot", "empty")
    one_line(sunlit("decompose", next(shot.rglob("*.png")), "--out", ""), "--out", "empty")


def test_debug_shows_the_traceback_and_keeps_the_exit_status(tmp_path):
    """With --debug a refusal once left as an uncaught exception (exit 1); now the traceback, the line, exit 2."""
    for args, env in ((["--debug"], None), ([], {"SUNLIT_DEBUG": "1"})):
        r = sunlit(*args, "estimate", tmp_path / "nothing-here", "--hfov", "60", env=env)
        assert r.returncode == 2 and "Traceback" in r.stderr, (r.returncode, r.stderr[-800:])
        assert r.stderr.strip().splitlines()[-1].startswith("sunlit estimate: error:"), r.stderr[-300:]


def test_click_precision_is_bounded_and_needs_a_shadow(shot):
    """A huge --click-px once overflowed (exit 1, "unexpected OverflowError"); without --shadow it did nothing."""
    base = [shot, "--poses", shot / "poses.json"]
    frame = _poses(shot)["frames"][0]["image"]
    spec = f"{frame}:40,100:40,60:70,104"
    for bad in ("1e300", "-1", "nan", "101"):
        one_line(sunlit("estimate", *base, "--shadow", spec, f"--click-px={bad}"), "--click-px", "100")
    one_line(sunlit("estimate", *base, "--click-px", "3"), "--click-px", "--shadow")


def test_a_file_without_a_video_stream_says_so(tmp_path):
    import imageio_ffmpeg

    audio = tmp_path / "sound.mp4"
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-loglevel", "error", "-y", "-f", "lavfi", "-i",
                    "sine=frequency=440:duration=1", "-c:a", "aac", str(audio)], check=True)
    one_line(sunlit("estimate", audio, "--hfov", "60"), "sound.mp4", "no video stream", "Audio")


def test_a_truncated_video_says_what_ffmpeg_found_wrong_in_it(tmp_path):
    """ffmpeg's last line is about its output pipe ("Error opening output files: Invalid argument"); the line
    about reading the file is the one to show."""
    import imageio_ffmpeg

    whole = tmp_path / "whole.mp4"
    w = imageio_ffmpeg.write_frames(str(whole), (64, 48), fps=8)
    w.send(None)
    for i in range(8):
        w.send(np.full((48, 64, 3), 20 * i, np.uint8).tobytes())
    w.close()
    (tmp_path / "cut.mp4").write_bytes(whole.read_bytes()[:1200])
    msg = one_line(sunlit("estimate", tmp_path / "cut.mp4", "--hfov", "60"), "cut.mp4", "cannot read video")
    assert "output file" not in msg.lower() and "codec" in msg, msg


def test_the_suggested_time_is_accepted():
    msg = one_line(sunlit("sun-position", "--lat", "40", "--lon", "-105", "--time", "2024-06-21"), "--time")
    suggestion = msg.split("write e.g. ")[1].split(" ")[0]
    r = sunlit("sun-position", "--lat", "40", "--lon", "-105", "--time", suggestion, "--json")
    assert r.returncode == 0, r.stderr
    assert "zenith_deg" in json.loads(r.stdout)


# ------------------------------------------------------------------ pose files as data


def test_poses_that_name_a_video_say_what_to_give(copy):
    """A poses.json naming a movie (or its frames as v.mp4#3) once read as an unreadable image or missing frames."""
    for name in ("clip.mp4", "clip.mp4#0"):
        (copy / "clip.mp4").write_bytes(b"\0" * 64)
        data = _poses(copy)
        data["frames"][0]["image"] = name
        _write_poses(copy, data)
        one_line(sunlit("estimate", copy, "--poses", copy / "poses.json"), "names a video", "folder of images")


def test_a_poses_file_with_a_byte_order_mark_is_read_and_a_boolean_is_not_a_number(copy, tmp_path):
    text = (copy / "poses.json").read_text()
    (copy / "poses.json").write_text("\ufeff" + text, encoding="utf-8")  # as some Windows editors save it
    r = sunlit("estimate", copy, "--poses", copy / "poses.json", "--method", "e2e")
    assert r.returncode == 0, r.stderr
    data = json.loads(text)
    data["hfov_deg"] = True  # once read as 1.0 deg
    _write_poses(copy, data)
    one_line(sunlit("estimate", copy, "--poses", copy / "poses.json"), "hfov_deg true", "not a number")


def test_a_frame_listed_twice_is_refused(copy):
    data = _poses(copy)
    data["frames"][2] = dict(data["frames"][0], R_world_from_camera=data["frames"][1]["R_world_from_camera"])
    _write_poses(copy, data)
    one_line(sunlit("estimate", copy, "--poses", copy / "poses.json", "--allow-unposed"), "frame_00.png",
             "listed twice")


def test_frames_of_different_sizes_need_their_own_hfov(copy, tmp_path):
    big = copy / "frame_02.png"
    Image.open(big).resize((192, 144)).save(big)
    one_line(sunlit("estimate", copy, "--poses", copy / "poses.json"), "different sizes", "frame_02.png", "hfov_deg")
    data = _poses(copy)
    data["frames"][2]["hfov_deg"] = 60.0  # its own field of view: accepted
    _write_poses(copy, data)
    r = sunlit("estimate", copy, "--poses", copy / "poses.json", "--method", "four-stage", "--json", tmp_path / "o.json")
    assert r.returncode == 0, r.stderr
    assert len(json.loads((tmp_path / "o.json").read_text())["frames"]) == 4


def test_a_static_folder_of_frames_of_different_sizes_is_refused(copy, tmp_path):
    static = tmp_path / "static"
    static.mkdir()
    shutil.copy(copy / "frame_00.png", static / "a.png")
    Image.open(copy / "frame_01.png").resize((192, 144)).save(static / "b.png")
    one_line(sunlit("estimate", static, "--hfov", "60"), "--hfov", "different sizes", "a.png", "b.png")


def test_rounded_rotations_pass_and_the_tolerance_is_given(copy, tmp_path):
    data = _poses(copy)
    for fr in data["frames"]:
        fr["R_world_from_camera"] = np.round(fr["R_world_from_camera"], 4).tolist()
    _write_poses(copy, data)
    r = sunlit("estimate", copy, "--poses", copy / "poses.json", "--method", "four-stage", "--json", tmp_path / "o.json")
    assert r.returncode == 0, r.stderr
    data["frames"][1]["R_world_from_camera"][0][0] += 0.01  # a shear, not rounding
    _write_poses(copy, data)
    one_line(sunlit("estimate", copy, "--poses", copy / "poses.json"), "frame 1", "tolerance 0.001", "4 decimals")


def test_rotation_check_snaps_rounded_poses_to_a_rotation():
    from estimator.core.errors import InputError
    from estimator.core.geometry import camera_pose, check_rotation

    R = np.round(camera_pose(37, 7, 3), 4)
    S = check_rotation(R)
    assert np.abs(S @ S.T - np.eye(3)).max() < 1e-12 and np.abs(S - R).max() < 1e-4
    with pytest.raises(InputError, match="tolerance"):
        check_rotation(R + np.diag([0.01, 0, 0]))


def test_unreadable_and_looping_frames_are_named(copy, tmp_path):
    (copy / "frame_01.png").write_bytes(b"not a png")
    r = sunlit("estimate", copy, "--poses", copy / "poses.json", "--method", "four-stage", "--json", tmp_path / "o.json")
    assert r.returncode == 0, r.stderr
    assert "frame_01.png" in r.stderr
    assert [s["image"] for s in json.loads((tmp_path / "o.json").read_text())["skipped"]] == ["frame_01.png"]
    static = tmp_path / "static"
    static.mkdir()
    shutil.copy(copy / "frame_00.png", static / "a.png")
    (static / "loop.png").symlink_to(static / "loop.png")  # a symbolic link to itself
    r = sunlit("estimate", static, "--hfov", "60", "--method", "four-stage", "--json", tmp_path / "s.json")
    assert r.returncode == 0, r.stderr
    assert "loop.png" in r.stderr
    assert [s["image"] for s in json.loads((tmp_path / "s.json").read_text())["skipped"]] == ["loop.png"]


def test_max_frames_is_honoured_with_poses(shot, tmp_path):
    out = tmp_path / "o.json"
    r = sunlit("estimate", shot, "--poses", shot / "poses.json", "--method", "four-stage", "--max-frames", "2",
               "--json", out)
    assert r.returncode == 0, r.stderr
    assert [f["image"] for f in json.loads(out.read_text())["frames"]] == ["frame_00.png", "frame_03.png"]


def test_options_that_would_do_nothing_are_refused(shot, tmp_path):
    base = [shot, "--poses", shot / "poses.json"]
    one_line(sunlit("estimate", *base, "--method", "e2e", "--crops", "64"), "--crops", "end-to-end")
    one_line(sunlit("estimate", shot, "--hfov", "60", "--allow-unposed"), "--allow-unposed", "--poses")
    one_line(sunlit("sky", "--model", "preetham", "--sun-elevation", "30", "--sun-azimuth", "0", "--turbidity", "3",
                    "--beta", "50", "--width", "64", "--out", tmp_path / "s.exr"), "--beta", "--model lm")
    assert not (tmp_path / "s.exr").exists()


def test_lm_sky_values_that_overflow_are_one_line_without_numpy_warnings(tmp_path):
    """--beta 1e308 once wrote a sunless sky (exit 0) under numpy's overflow warning; --w-sun 1e308 warned, then
    refused."""
    base = ["sky", "--model", "lm", "--sun-elevation", "30", "--sun-azimuth", "0", "--turbidity", "3", "--width",
            "16", "--out", tmp_path / "s.exr"]
    for extra, words in ((["--beta", "1e308"], ("--beta", "1e+06")), (["--kappa", "1e308"], ("--kappa", "10")),
                         (["--w-sun", "1e308", "1e308", "1e308"], ("non-finite", "nothing written"))):
        r = sunlit(*base, *extra, env={"PYTHONWARNINGS": "default"})  # a subprocess: its own stderr
        one_line(r, *words)
        assert "Warning" not in r.stderr, r.stderr
    assert not (tmp_path / "s.exr").exists()


# ------------------------------------------------------------------ sizes, draft mode


def test_decompose_refuses_tiny_and_flat_images(tmp_path):
    Image.new("RGB", (1, 1), (90, 90, 90)).save(tmp_path / "dot.png")
    Image.new("RGB", (200, 120), (50, 60, 70)).save(tmp_path / "flat.png")
    one_line(sunlit("decompose", tmp_path / "dot.png", "--out", tmp_path / "d"), "dot.png", "too small")
    one_line(sunlit("decompose", tmp_path / "flat.png", "--out", tmp_path / "d"), "flat.png", "flat colour")
    from estimator.exr import write_exr

    sky = np.linspace(0.05, 2.0, 200 * 120 * 3, dtype=np.float32).reshape(120, 200, 3)
    write_exr(tmp_path / "neg.exr", -sky)  # once decomposed, exit 0, as if it were an image
    one_line(sunlit("decompose", tmp_path / "neg.exr", "--out", tmp_path / "d"), "neg.exr", "black")
    assert not (tmp_path / "d").exists()


def test_decompose_reads_a_large_jpeg_in_draft_mode(tmp_path):
    """A 24 MP JPEG: decoded at a reduced scale (as `sunlit estimate` does), so the peak stays far below the
    400 MB that its full-size float copy alone would take."""
    big = tmp_path / "big.jpg"
    rng = np.random.default_rng(0)
    small = rng.integers(0, 255, (75, 100, 3), dtype=np.uint8)
    Image.fromarray(small).resize((6000, 4000), Image.BILINEAR).save(big, quality=80)
    code = ("import resource, sys; from intrinsic.evaluate import decompose; "
            f"decompose([{str(big)!r}], None, {str(tmp_path / 'd')!r}); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024)")
    base = ("import resource, numpy, onnxruntime, PIL.Image, OpenEXR; from intrinsic.infer import load; load(); "
            "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024)")
    peak = int(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    idle = int(subprocess.run([sys.executable, "-c", base], capture_output=True, text=True, check=True).stdout)
    assert peak - idle < 150, (peak, idle)  # MB above the loaded model; full-size decoding took > 500
    assert json.loads((tmp_path / "d/decompose.json").read_text())[0]["image"].endswith("big.jpg")


# ------------------------------------------------------------------ nothing left that blocks a retry


def test_decompose_of_a_truncated_second_image_leaves_nothing(shot, tmp_path):
    a = tmp_path / "a.png"
    shutil.copy(shot / "frame_00.png", a)
    data = (shot / "frame_01.png").read_bytes()
    (tmp_path / "b.png").write_bytes(data[: len(data) // 3])
    out = tmp_path / "out"
    one_line(sunlit("decompose", a, tmp_path / "b.png", "--out", out), "b.png")
    assert not out.exists() or not list(out.iterdir())


def test_a_failed_train_leaves_nothing_that_blocks_the_retry(tmp_path):
    pytest.importorskip("torch")
    not_data = tmp_path / "frames"
    not_data.mkdir()
    run = tmp_path / "run"
    args = ["train", "single", "--preset", "tiny", "--data", not_data, "--out", run]
    first = one_line(sunlit(*args), "--data")
    assert not run.exists()
    second = one_line(sunlit(*args), "--data")  # the same refusal, not "already holds a run"
    assert second == first
    # leftovers of a run killed before its first checkpoint do not block either
    run.mkdir()
    (run / "config.yaml").write_text("train: {}\ndata: [x]\n")
    (run / "log.csv").write_text("epoch\n")
    assert one_line(sunlit(*args), "--data") == first
    assert not (run / "config.yaml").exists()


def test_a_dataset_yaml_without_samples_does_not_block_the_retry(tmp_path):
    from datagen.config import load_config
    from datagen.render import prepare_dataset
    from estimator.core.errors import InputError

    cfg = load_config(None, "panorama")
    out = tmp_path / "ds"
    prepare_dataset(cfg, out, 4, 1, False, "panorama")
    prepare_dataset(cfg, out, 4, 2, False, "panorama")  # another seed: nothing was rendered, so allowed
    assert "seed: 2" in (out / "dataset.yaml").read_text()
    with pytest.raises(InputError, match="--seed"):
        prepare_dataset(cfg, tmp_path / "neg", 4, -1, False, "panorama")
    assert not (tmp_path / "neg").exists()
    (out / "pano_000000").mkdir()  # once a sample exists the dataset is protected
    with pytest.raises(InputError, match="another configuration or seed"):
        prepare_dataset(cfg, out, 4, 3, False, "panorama")


# ------------------------------------------------------------------ Ctrl-C

INTERRUPT_AT_IMPORT = """
import importlib.abc, os, signal, sys, time
sys.argv[0] = "sunlit"
class Interrupt(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name == {module!r}:
            try:
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)
            except KeyboardInterrupt:
                {handler}
sys.meta_path.insert(0, Interrupt())
from estimator.cli import main
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.parametrize("module, handler", [
    ("estimator.cli_estimate", "raise"),  # while the subcommands are registered
    ("onnxruntime", "raise"),  # inside the command, while it imports
    # what a C extension does with an interrupt during its initialisation: an ImportError instead
    ("onnxruntime", "raise ImportError('initialization failed')"),
])
def test_ctrl_c_during_imports_is_exit_130_in_one_line(shot, module, handler):
    code = INTERRUPT_AT_IMPORT.format(module=module, handler=handler)
    r = subprocess.run([sys.executable, "-c", code, "estimate", shot, "--poses", shot / "poses.json"],
                       check=False, capture_output=True, text=True)
    one_line(r, "interrupted", code=130)
    assert "sun:" not in r.stdout


def test_ctrl_c_after_the_command_is_still_130(shot, tmp_path):
    """A Ctrl-C in the last moments (here: in an atexit callback) was lost, exit 0."""
    code = ("import atexit, os, signal, sys, time; sys.argv[0] = 'sunlit'\n"
            "atexit.register(lambda: (os.kill(os.getpid(), signal.SIGINT), time.sleep(0.05)))\n"
            "from estimator.cli import main\nsys.exit(main(sys.argv[1:]))\n")
    r = subprocess.run([sys.executable, "-c", code, "sun-position", "--lat", "40", "--lon", "0", "--time",
                        "2024-06-21T12:00:00+00:00"], check=False, capture_output=True, text=True)
    one_line(r, "interrupted", code=130)


def test_a_swallowed_interrupt_still_ends_with_130_and_commits_nothing(tmp_path):
    from estimator import cli
    from estimator.outputs import PendingOutputs, clear_interrupt, note_interrupt

    class Args:
        command, debug = "x", False

        @staticmethod
        def func(args):  # a library that caught the KeyboardInterrupt and went on
            note_interrupt()
            return 0

    try:
        with pytest.raises(KeyboardInterrupt):
            cli._run(Args())
        with pytest.raises(KeyboardInterrupt), PendingOutputs() as p:
            p.stage(tmp_path / "o.json", "--json").write_text("{}")
            p.commit()
    finally:  # the flag is the process's: a later test's commit must not see this one's interrupt
        clear_interrupt()
    assert not (tmp_path / "o.json").exists() and not list(tmp_path.iterdir())


@pytest.mark.slow
def test_ctrl_c_at_random_moments_of_an_estimate(shot, tmp_path):
    """Spread over an estimate (after the interpreter's own start-up, which no program can catch)."""
    results = []
    for delay in (0.3, 0.6, 0.9, 1.2, 1.6, 2.0, 2.5, 3.0):
        p = subprocess.Popen([sys.executable, "-m", "estimator.cli", "estimate", shot, "--poses", shot / "poses.json",
                              "--json", tmp_path / "o.json", "--plot", tmp_path / "o.png"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        if p.poll() is not None:
            p.communicate()
            break
        p.send_signal(signal.SIGINT)
        _, err = p.communicate()
        lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("warning")]
        landed = (tmp_path / "o.json").exists()
        assert (tmp_path / "o.png").exists() == landed, (delay, err)  # both files, or neither
        if landed:  # the Ctrl-C came after the answer was in place: too late to undo, so the estimate's own end
            assert p.returncode == 0 and "sun_world" in json.loads((tmp_path / "o.json").read_text()), (delay, err)
            (tmp_path / "o.json").unlink()
            (tmp_path / "o.png").unlink()
        results.append((delay, p.returncode, lines, landed))
    assert results and not list(tmp_path.glob(".o.*"))  # no staged file left behind
    for delay, rc, lines, landed in results:
        assert landed or (rc == 130 and len(lines) == 1 and lines[0].endswith("interrupted")), (delay, rc, lines)
    assert any(not landed for *_, landed in results)  # the early moments are before the answer


# a Ctrl-C between the two files' moves (os.replace is where it would have cut them apart)
INTERRUPT_IN_COMMIT = """import os, signal, sys
sys.argv[0] = 'sunlit'
from estimator import outputs
moves = []
def replace(src, dst, _replace=os.replace):
    _replace(src, dst)
    if os.path.basename(dst) in ("o.json", "o.png"):  # the command's own outputs, not a library's files
        moves.append(dst)
        if len(moves) == {after}:
            os.kill(os.getpid(), signal.SIGINT)
outputs.os.replace = replace
from estimator.cli import main
sys.exit(main(sys.argv[1:]))
"""


# a Ctrl-C just before the commit: nothing may land
INTERRUPT_BEFORE_COMMIT = """import os, signal, sys
sys.argv[0] = 'sunlit'
from estimator import outputs
commit = outputs.PendingOutputs.commit
def interrupted_commit(self):
    os.kill(os.getpid(), signal.SIGINT)
    commit(self)
outputs.PendingOutputs.commit = interrupted_commit
from estimator.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_ctrl_c_just_before_the_outputs_land_is_130_with_none_of_them(shot, tmp_path):
    j, plot = tmp_path / "o.json", tmp_path / "o.png"
    j.write_text("the previous answer")
    r = subprocess.run([sys.executable, "-c", INTERRUPT_BEFORE_COMMIT, "estimate", shot, "--poses", shot / "poses.json",
                        "--json", j, "--plot", plot], check=False, capture_output=True, text=True)
    one_line(r, "interrupted", code=130)
    assert j.read_text() == "the previous answer" and sorted(x.name for x in tmp_path.iterdir()) == ["o.json"]


def test_a_ctrl_c_just_before_a_sky_lands_is_130_with_the_previous_file(tmp_path):
    out = tmp_path / "s.exr"
    out.write_bytes(b"the previous sky")
    r = subprocess.run([sys.executable, "-c", INTERRUPT_BEFORE_COMMIT, "sky", "--model", "preetham",
                        "--sun-elevation", "30", "--sun-azimuth", "0", "--turbidity", "3", "--width", "32", "--out", out],
                       check=False, capture_output=True, text=True)
    one_line(r, "interrupted", code=130)
    assert out.read_bytes() == b"the previous sky" and [x.name for x in tmp_path.iterdir()] == ["s.exr"]


@pytest.mark.parametrize("after", [1, 2])
def test_a_ctrl_c_while_the_outputs_land_lands_them_all_and_ends_0(shot, tmp_path, after):
    """Exit 130 promises that nothing landed; once the first output is in place the others follow, and the
    command ends as it would have (before: the JSON in place, no plot, exit 130)."""
    j, plot = tmp_path / "o.json", tmp_path / "o.png"
    r = subprocess.run([sys.executable, "-c", INTERRUPT_IN_COMMIT.format(after=after), "estimate", shot,
                        "--poses", shot / "poses.json", "--json", j, "--plot", plot],
                       check=False, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "sun_world" in json.loads(j.read_text()) and plot.stat().st_size > 1000
    assert f"wrote {j}" in r.stdout and "interrupted" not in r.stderr
    assert sorted(x.name for x in tmp_path.iterdir()) == ["o.json", "o.png"]


# ------------------------------------------------------------------ skies, file modes


@pytest.mark.parametrize("el", ["-90", "-5", "-1"])
def test_a_sky_with_the_sun_below_the_horizon_is_refused(tmp_path, el):
    out = tmp_path / "s.exr"
    for model in ("preetham", "lm"):
        one_line(sunlit("sky", "--model", model, "--sun-elevation", el, "--sun-azimuth", "0", "--turbidity", "3",
                        "--width", "64", "--out", out), "--sun-elevation", "below the horizon")
    assert not out.exists()


def test_a_low_preetham_sun_is_clamped_and_says_so(tmp_path):
    from estimator.exr import read_exr

    out = tmp_path / "s.exr"
    r = sunlit("sky", "--model", "preetham", "--sun-elevation", "5", "--sun-azimuth", "0", "--turbidity", "10",
               "--width", "128", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "clamped" in r.stderr
    assert read_exr(out).min() >= 0


def test_a_sky_output_that_cannot_be_written_is_refused_before_rendering(tmp_path):
    folder = tmp_path / "x.exr"
    folder.mkdir()
    for out, words in ((folder, ["--out", "folder"]), ("/proc/sky.exr", ["--out", "pseudo"])):
        one_line(sunlit("sky", "--model", "lm", "--sun-elevation", "30", "--sun-azimuth", "0", "--turbidity", "3",
                        "--width", "64", "--out", out), *words)


def test_new_exr_files_get_the_umask_mode(tmp_path):
    out = tmp_path / "s.exr"
    old = os.umask(0o022)
    try:
        r = sunlit("sky", "--model", "lm", "--sun-elevation", "30", "--sun-azimuth", "0", "--turbidity", "3",
                   "--width", "64", "--out", out)
    finally:
        os.umask(old)
    assert r.returncode == 0, r.stderr
    assert out.stat().st_mode & 0o777 == 0o644
    os.chmod(out, 0o640)  # a file it replaces keeps its mode
    r = sunlit("sky", "--model", "lm", "--sun-elevation", "31", "--sun-azimuth", "0", "--turbidity", "3",
               "--width", "64", "--out", out)
    assert r.returncode == 0 and out.stat().st_mode & 0o777 == 0o640


@pytest.mark.parametrize("buffered", [True, False])
def test_a_reader_that_goes_away_is_not_an_error(buffered):
    """``sunlit ... | head``: the pipe's reader closes before the output is written; the command ends quietly
    with the shell's status for it, without a traceback or an error line, whether its output was buffered
    until the end (as a user's shell gives it) or written at once."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONUNBUFFERED"}
    if not buffered:
        env["PYTHONUNBUFFERED"] = "1"
    for args in (["sun-position", "--lat", "48", "--lon", "2", "--time", "2026-06-21T12:00:00+02:00"],
                 ["--version"]):
        r, w = os.pipe()
        os.close(r)
        try:
            p = subprocess.run([sys.executable, "-m", "estimator.cli", *args], stdout=w, stderr=subprocess.PIPE,
                               text=True, timeout=120, check=False, env=env)
        finally:
            os.close(w)
        assert p.returncode == 141 and p.stderr == "", (args, p.returncode, p.stderr)


def test_addon_build_out_may_name_the_zip_and_never_a_file_as_folder(tmp_path):
    blocker = tmp_path / "taken"
    blocker.write_text("x")
    res = sunlit("addon", "build", "--out", blocker, "--no-wheels")
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "is a file, not a folder" in res.stderr
    res = sunlit("addon", "build", "--out", blocker / "deeper" / "mine.zip", "--no-wheels")
    assert res.returncode == 2 and "a folder above it is a file" in res.stderr
    res = sunlit("addon", "build", "--out", tmp_path / "sub" / "mine.zip", "--no-wheels")
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "sub" / "mine.zip").is_file() and "mine.zip" in res.stdout


def test_scene_cue_data_is_other_families_and_only_for_a_calibration(tmp_path, shot):
    """--scene-cue-data calibrates the scene cues on other scene families: refused without --calibrate, and
    refused where it names a --data folder (the validation footage would count twice)."""
    one_line(sunlit("eval", "estimator", "--method", "fused", "--data", str(shot.parent), "--scene-cue-data",
                    str(tmp_path), "--out", str(tmp_path / "r")), "--scene-cue-data", "--calibrate")
    one_line(sunlit("eval", "estimator", "--method", "fused", "--calibrate", "--data", str(shot.parent),
                    "--scene-cue-data", str(shot.parent) + "/", "--out", str(tmp_path / "r")),
             "--scene-cue-data", "also a --data folder")
    one_line(sunlit("eval", "estimator", "--data", str(shot.parent), "--scene-cue-data", str(tmp_path),
                    "--out", str(tmp_path / "r")), "--scene-cue-data", "only with --method fused")
