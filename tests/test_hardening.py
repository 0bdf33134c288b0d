"""Inputs that do not belong together, outputs checked before the work, large and rotated footage, videos read
by seeking (tier 3: the command line on real files)."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image
from synthetic import sequence

CLI = [sys.executable, "-m", "estimator.cli", "estimate"]


def run(args, env=None):
    """``sunlit estimate ARGS`` in this process (tests/cli_runner.py), or a subprocess with its own environment."""
    from cli_runner import run_cli

    return run_cli(["estimate", *args], env=env)


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    root = tmp_path_factory.mktemp("shots")
    a, _ = sequence(root / "shotA", frames=4, el=30.0, az=100.0)
    b, _ = sequence(root / "shotB", frames=4, el=50.0, az=250.0)
    return a, b


def _one_line_error(r, *words):
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln and not ln.startswith("warning")]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    for w in words:
        assert w in lines[0], lines[0]
    return lines[0]


def test_poses_of_another_shot_are_refused_naming_both(shots, tmp_path):
    a, b = shots
    out = tmp_path / "x.json"
    msg = _one_line_error(run([b, "--poses", a / "poses.json", "--json", out]), "shotA", "shotB")
    assert "same frames" in msg and not out.exists()
    img = b / "frame_00.png"  # a single image with another folder's poses
    _one_line_error(run([img, "--poses", a / "poses.json"]), "poses")
    empty = tmp_path / "empty"
    empty.mkdir()
    _one_line_error(run([empty, "--poses", a / "poses.json"]), "empty", "shotA")


def test_a_poses_file_that_misses_frames_is_refused_unless_allowed(shots, tmp_path):
    a, _ = shots
    shot = tmp_path / "shot"
    shutil.copytree(a, shot)
    poses = json.loads((shot / "poses.json").read_text())
    poses["frames"] = poses["frames"][:3]  # 3 poses for 4 frames
    (shot / "poses.json").write_text(json.dumps(poses))
    _one_line_error(
        run([shot, "--poses", shot / "poses.json", "--method", "e2e"]), "1 frame", "--allow-unposed"
    )
    r = run(
        [
            shot,
            "--poses",
            shot / "poses.json",
            "--method",
            "e2e",
            "--allow-unposed",
            "--json",
            tmp_path / "o.json",
        ]
    )
    assert r.returncode == 0, r.stderr
    assert "dropping 1 frame" in r.stderr
    assert len(json.loads((tmp_path / "o.json").read_text())["frames"]) == 3


def test_zero_max_frames_is_refused(shots):
    _one_line_error(run([shots[0], "--poses", shots[0] / "poses.json", "--max-frames", "0"]), "--max-frames")


def test_outputs_are_checked_before_the_work(shots, tmp_path):
    a, _ = shots
    base = [a, "--poses", a / "poses.json", "--method", "e2e"]
    _one_line_error(run(base + ["--json", tmp_path]), "--json", "folder")
    _one_line_error(run(base + ["--json", "/proc/sunlit.json"]), "--json", "pseudo")
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    _one_line_error(run(base + ["--plot", blocker / "p.png"]), "--plot", "not a folder")
    # a plot that fails at the end (a format matplotlib cannot write) leaves no JSON behind
    out = tmp_path / "late.json"
    r = run(base + ["--json", out, "--plot", tmp_path / "plot.unknownformat"])
    assert r.returncode != 0 and "Traceback" not in r.stderr and not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".late")]


def test_the_json_keeps_the_destination_mode_and_follows_a_symlink(shots, tmp_path):
    a, _ = shots
    target = tmp_path / "real.json"
    target.write_text("{}")
    os.chmod(target, 0o640)
    link = tmp_path / "link.json"
    link.symlink_to(target)
    r = run([a, "--poses", a / "poses.json", "--method", "e2e", "--json", link])
    assert r.returncode == 0, r.stderr
    assert link.is_symlink() and "sun_world" in json.loads(target.read_text())
    assert (target.stat().st_mode & 0o777) == 0o640


def test_an_oversized_frame_gets_a_clear_message(tmp_path):
    big = tmp_path / "big.png"
    Image.fromarray(np.full((1100, 1200, 3), 90, np.uint8)).save(big)
    r = run([big, "--hfov", "60"], env={"SUNLIT_MAX_MEGAPIXELS": "1"})
    _one_line_error(r, "1.3 MP", "ceiling")
    for bad in ("abc", "nan", "", "0", "-1"):  # once ignored, or a ceiling that refused every frame
        _one_line_error(run([big, "--hfov", "60"], env={"SUNLIT_MAX_MEGAPIXELS": bad}), "SUNLIT_MAX_MEGAPIXELS",
                        "positive")


def test_a_large_frame_is_reduced_while_decoding(tmp_path):
    from estimator.footage import read_image

    p = tmp_path / "wide.png"
    Image.fromarray(np.tile(np.linspace(0, 255, 4000).astype(np.uint8)[None, :, None], (1000, 1, 3))).save(p)
    arr, size = read_image(p, 160)
    assert size == (4000, 1000) and arr.shape == (40, 160, 3)
    assert abs(int(arr[20, 80, 0]) - 128) < 4  # the same picture, smaller


def test_exif_orientation_is_applied(tmp_path):
    from estimator.footage import read_image

    img = np.zeros((60, 120, 3), np.uint8)
    img[:, :60] = 255  # left half white as stored
    p = tmp_path / "phone.jpg"
    exif = Image.Exif()
    exif[0x0112] = 6  # "rotate 90 CW to display", as phones write portrait shots
    Image.fromarray(img).save(p, exif=exif, quality=95)
    arr, _ = read_image(p, 160)
    assert arr.shape[:2] == (120, 60)  # shown upright: portrait
    assert arr[:50].mean() > 200 and arr[70:].mean() < 50  # the stored left half is now on top


def _write_clip(path, n=30, size=(96, 72), fps=10):
    import imageio.v2 as iio

    with iio.get_writer(str(path), fps=fps, codec="libx264", quality=9, macro_block_size=8) as w:
        for i in range(n):
            w.append_data(np.full((size[1], size[0], 3), 8 * i, np.uint8))


def test_a_video_decodes_only_the_sampled_frames(tmp_path):
    from estimator.footage import load_footage

    clip = tmp_path / "clip.mp4"
    _write_clip(clip)
    fo = load_footage(clip, hfov_deg=60, max_frames=4, warn=lambda m: None)
    assert fo.names == ["clip.mp4#0", "clip.mp4#10", "clip.mp4#19", "clip.mp4#29"]
    for name, fr in zip(fo.names, fo.frames):
        i = int(name.split("#")[1])
        assert abs(float(fr.mean()) - 8 * i) < 6, (name, fr.mean())  # the frame at that index, by seeking


def test_an_empty_or_broken_video_is_one_clear_line(tmp_path):
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    msg = _one_line_error(run([empty, "--hfov", "60"]), "empty")
    assert "ffmpeg version" not in msg
    junk = tmp_path / "junk.mov"
    junk.write_bytes(os.urandom(4000))
    msg = _one_line_error(run([junk, "--hfov", "60"]), "junk.mov")
    assert "ffmpeg version" not in msg and "configuration:" not in msg


def test_top_level_hfov_errors_are_not_blamed_on_a_frame(shots, tmp_path):
    a, _ = shots
    poses = json.loads((a / "poses.json").read_text())
    poses["hfov_deg"] = 500
    shot = tmp_path / "s"
    shutil.copytree(a, shot)
    (shot / "poses.json").write_text(json.dumps(poses))
    before = sorted(q.relative_to(tmp_path) for q in tmp_path.rglob("*"))
    out = tmp_path / "sun.json"
    msg = _one_line_error(run([shot, "--poses", shot / "poses.json", "--json", out]), "hfov_deg")
    assert "frame 0" not in msg and msg.count("--poses") == 1
    # refused before any work: no output, nothing new beside the footage
    assert not out.exists() and sorted(q.relative_to(tmp_path) for q in tmp_path.rglob("*")) == before


def test_years_outside_spa_are_refused():
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "estimator.cli",
            "sun-position",
            "--lat",
            "40",
            "--lon",
            "-105",
            "--time",
            "7000-06-01T12:00:00+00:00",
        ],
        capture_output=True,
        text=True,
    )
    _one_line_error(r, "6000")


def test_the_cli_entry_point_runs_twice_in_one_process(capsys):
    from estimator import cli

    args = ["sun-position", "--lat", "40", "--lon", "-105", "--time", "2020-06-01T12:00:00+00:00", "--json"]
    assert cli.main(args) == 0 and cli.main(args) == 0  # no "conflicting subparser" on the second build
    assert capsys.readouterr().out.count("zenith_deg") == 2


def test_a_missing_extra_is_named_in_one_line(tmp_path):
    """What `pip install sunlit` without extras meets: render and train name the extra that brings them."""
    code = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("torch", "bpy", "trimesh"):
            raise ModuleNotFoundError("No module named " + repr(name), name=name)
sys.meta_path.insert(0, Block())
import importlib.util
importlib.util.find_spec = (lambda f: (lambda n, *a: None if n in ("bpy", "trimesh") else f(n, *a)))(importlib.util.find_spec)
from estimator.cli import main
sys.exit(main(sys.argv[1:]))
"""
    run = lambda *a: subprocess.run([sys.executable, "-c", code, *a], capture_output=True, text=True)  # noqa: E731
    r = run("render", "--preset", "panorama", "--out", str(tmp_path / "r"))
    assert r.returncode == 2 and "sunlit[render]" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = run("train", "single", "--preset", "tiny", "--data", str(tmp_path), "--out", str(tmp_path / "t"))
    assert r.returncode == 2 and "sunlit[train]" in r.stderr and len(r.stderr.strip().splitlines()) == 1
