"""The Blender extension: build the zip, install it into a temporary user folder with the pip bpy module,
run the operator on a clip made from a sequence, and compare with ``sunlit estimate`` (tier 2/3)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from synthetic import sequence

from estimator.core.geometry import angular_error_deg

pytestmark = pytest.mark.slow  # Blender, training or the add-on: left out of `make test-fast`

DRIVER = Path(__file__).with_name("addon_driver.py")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    from blender_addon.build import build_extension

    d = tmp_path_factory.mktemp("addon")
    zip_path = build_extension(d, pythons=[f"{sys.version_info.major}.{sys.version_info.minor}"], wheels=True)
    seq_dir, truth = sequence(d / "seq", frames=4, size=(160, 120))
    return zip_path, seq_dir


def drive(built, scenario, tmp_path, **env_extra):
    zip_path, seq_dir = built
    env = {**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "blender-user"), **env_extra}
    r = subprocess.run([sys.executable, str(DRIVER), str(zip_path), str(seq_dir), scenario], capture_output=True,
                       text=True, env=env, timeout=600)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    assert r.returncode == 0 and lines, r.stdout[-2000:] + r.stderr[-3000:]
    return json.loads(lines[-1][7:])


def cli_estimate(seq_dir, tmp_path, *extra):
    out = tmp_path / "cli.json"
    subprocess.run([sys.executable, "-m", "estimator.cli", "estimate", str(seq_dir), "--json", str(out), *extra],
                   check=True, capture_output=True)
    return json.loads(out.read_text())


def test_zip_layout(built):
    import zipfile

    zip_path, _ = built
    names = zipfile.ZipFile(zip_path).namelist()
    assert "blender_manifest.toml" in names and "__init__.py" in names and "estimator/assets/sunnet-compact.onnx" in names
    manifest = zipfile.ZipFile(zip_path).read("blender_manifest.toml").decode()
    assert 'id = "sunlit"' in manifest and "onnxruntime" in manifest and "scikit_learn" in manifest
    assert "imageio_ffmpeg" in manifest  # movie clips decode with the bundled ffmpeg
    assert all(n[len("wheels/"):] in manifest for n in names if n.startswith("wheels/"))


def test_static_camera_matches_cli(built, tmp_path):
    r = drive(built, "static", tmp_path)
    assert r["installed"] and r["run"] == {"result": ["FINISHED"]}
    assert r["props"]["static_camera"] is True
    cli = cli_estimate(built[1], tmp_path, "--hfov", "60", "--method", "four-stage")  # static: world = 1st camera
    expected = np.asarray(r["R0"]) @ np.asarray(cli["sun_world"])  # the add-on's world = scene camera orientation
    assert angular_error_deg(r["lamp"], expected) < 0.5
    assert angular_error_deg(r["sun_world"], r["lamp"]) < 1e-4


def test_animated_camera_matches_cli_and_sets_sky(built, tmp_path):
    r = drive(built, "animated", tmp_path)
    assert r["run"] == {"result": ["FINISHED"]} and r["static"] is False
    seq_dir = built[1]
    cli = cli_estimate(seq_dir, tmp_path, "--poses", str(seq_dir / "poses.json"))
    assert angular_error_deg(r["lamp"], cli["sun_world"]) < 0.5
    assert angular_error_deg(r["sky_dir"], r["lamp"]) < 1e-4
    assert r["catcher"]
    assert r["world"] == "Sunlit Sky" and r["old_world_kept"]  # a new world; the artist's stays in the file
    from estimator.core.world import sun_lamp

    sky = cli.get("sky")  # the default method fuses the end-to-end network, whose sky sets the lamp
    want = sun_lamp(r["lamp"], sky["turbidity"] if sky else 3.0, sky)  # the estimate's, not a fixed 4.0
    assert abs(r["lamp_energy"] - want.strength * max(want.colour)) < 1e-3 * want.strength
    assert abs(np.degrees(r["lamp_angle"]) - want.angle_deg) < 1e-3 and max(r["lamp_color"]) == pytest.approx(1.0)
    assert "lamp" in r["status"]


def test_an_hdri_world_keeps_every_node_and_its_sun_turns_onto_the_estimate(built, tmp_path):
    from estimator.core.geometry import elevation_azimuth, sun_vector
    from estimator.core.sky import LMParams, render_lm
    from estimator.core.world import euler_xyz_matrix
    from estimator.exr import write_exr

    texture_sun = sun_vector(25.0, 140.0)  # where the sun sits in the image itself
    hdri, overcast = tmp_path / "sky.exr", tmp_path / "overcast.exr"
    write_exr(hdri, render_lm(1024, LMParams(25.0, 140.0, 3.0, (4e4, 3.6e4, 3e4), (0.4, 0.5, 0.7), 150.0, 0.02)))
    write_exr(overcast, render_lm(256, LMParams(40.0, 10.0, 9.0, (0.0, 0.0, 0.0), (0.5, 0.5, 0.5), 150.0, 0.02)))
    r = drive(built, "hdri", tmp_path, SUNLIT_TEST_HDRI=str(hdri), SUNLIT_TEST_OVERCAST=str(overcast))
    assert "not a Sun lamp" in r["not_a_lamp"]["error"]  # refused before anything changed:
    assert r["not_a_lamp_rotation"] == pytest.approx([0.0, 0.0, 0.7]) and r["not_a_lamp_same_nodes"]
    assert r["run"] == {"result": ["FINISHED"]}, r["run"]
    assert r["same_nodes"] and r["world"] == "Artist HDRI"  # only the Mapping rotation changed
    seen = euler_xyz_matrix(r["rotation"]).T @ texture_sun  # the node maps world d to texture R d
    el, az = elevation_azimuth(seen)
    est_el, est_az = elevation_azimuth(np.asarray(r["sun_world"]))
    assert abs((az - est_az + 180) % 360 - 180) < 2.0
    assert abs(r["elevation_difference"] - (el - est_el)) < 0.5 and "HDRI turned" in r["status"]
    assert r["lamp_energy"] > 0
    assert "no distinct sun" in r["overcast"]["error"] and r["overcast_rotation_same"]


def test_e2e_method_sets_lamp_and_sky_turbidity(built, tmp_path):
    from estimator.core.inference import shipped_model

    r = drive(built, "e2e", tmp_path)
    if shipped_model("e2e") is None:  # this version ships no end-to-end model: a clear error, nothing changed
        assert "no end-to-end model" in r["run"]["error"] and r["sky_turbidity"] is None
        return
    assert r["run"] == {"result": ["FINISHED"]} and "(e2e)" in r["status"]
    seq_dir = built[1]
    cli = cli_estimate(seq_dir, tmp_path, "--poses", str(seq_dir / "poses.json"), "--method", "e2e")
    assert angular_error_deg(r["lamp"], cli["sun_world"]) < 0.5
    assert abs(r["turbidity"] - cli["sky"]["turbidity"]) < 1e-3 and r["turbidity"] != 9.5
    assert abs(r["sky_turbidity"] - r["turbidity"]) < 1e-3


def test_fused_method_matches_cli_and_says_how_sure_it_is(built, tmp_path):
    r = drive(built, "fused", tmp_path)
    assert r["run"] == {"result": ["FINISHED"]}, r["run"]
    seq_dir = built[1]
    cli = cli_estimate(seq_dir, tmp_path, "--poses", str(seq_dir / "poses.json"), "--method", "fused")
    assert angular_error_deg(r["lamp"], cli["sun_world"]) < 0.5
    p = r["props"]
    assert abs(p["confidence"] - cli["confidence"]) < 1e-4 and p["uncertain"] == cli["uncertain"]
    assert "confidence" in p["status"] and ("UNCERTAIN" in p["status"]) == cli["uncertain"]
    assert any(t.startswith("Confidence") for t in r["panel"])
    if cli["uncertain"]:
        assert any(t.startswith("Uncertain:") for t in r["panel"])
        assert "Sun from Shadow (recommended: the estimate is uncertain)" in r["panel"]
    else:
        assert "Sun from Shadow" in r["panel"]
    assert any("needs Cycles" in t for t in r["panel_eevee"])
    assert not any("needs Cycles" in t for t in r["panel_cycles"])
    fired = [k for k, v in cli["cues"].items() if v["fired"]]
    assert all(k in p["cues_summary"] for k in fired)


def test_the_modal_job_steps_with_progress_cancels_and_fails_cleanly(built, tmp_path):
    r = drive(built, "job", tmp_path)
    prog = r["progress"]
    assert prog[0] == 0.0 and prog[-1] == 1.0 and all(b >= a for a, b in zip(prog, prog[1:]))
    assert len(prog) >= 5  # one step per frame read (4 frames), then the estimate
    assert "reading" in r["states"] and r["states"][-1] == "done"
    assert r["run"] == {"result": ["FINISHED"]}
    assert angular_error_deg(r["job_sun"], r["lamp"]) < 1e-4  # stepped and blocking give the same sun
    assert r["cancel_state"] == "cancelled" and r["cancel_objects_same"]
    assert r["fail_state"] == "failed" and "frame_03.png" in r["fail_error"] and "missing" in r["fail_error"]
    assert r["hidden"] == {"blocking": True, "clip": True}  # the redo panel cannot re-run an estimate


def test_a_movie_clip_gives_the_image_sequence_estimate(built, tmp_path):
    import imageio_ffmpeg
    from PIL import Image

    seq_dir = built[1]
    poses = json.loads((seq_dir / "poses.json").read_text())
    frames = [np.asarray(Image.open(seq_dir / f["image"]).convert("RGB")) for f in poses["frames"]]
    movie = tmp_path / "plate.mp4"
    h, w = frames[0].shape[:2]
    writer = imageio_ffmpeg.write_frames(str(movie), (w, h), fps=24, codec="libx264", pix_fmt_out="yuv444p",
                                         output_params=["-qp", "0", "-metadata", "location=+48.8584+002.2945/",
                                                        "-metadata", "creation_time=2024-06-21T09:30:12Z"],
                                         macro_block_size=8)
    writer.send(None)
    for f in frames:
        writer.send(np.ascontiguousarray(f))
    writer.close()
    r = drive(built, "movie", tmp_path, SUNLIT_TEST_MOVIE=str(movie))
    assert r["movie_source"] == "MOVIE" and r["movie_frames"] == len(frames)
    assert r["run_sequence"] == {"result": ["FINISHED"]} and r["run_movie"] == {"result": ["FINISHED"]}, r
    assert angular_error_deg(r["sun_movie"], r["sun_sequence"]) < 1.0
    # place and time from the movie's metadata: the solar elevation, the footage's azimuth, the scene's north
    from estimator.core.geometry import elevation_azimuth
    from estimator.core.solar import solar_position_noaa

    p = r["placed"]
    assert r["run_placed"] == {"result": ["FINISHED"]} and p["has_placement"]
    assert p["time_text"].startswith("2024-06-21T09:30:12") and abs(p["latitude"] - 48.8584) < 1e-3
    sol = solar_position_noaa(48.8584, 2.2945, "2024-06-21T09:30:12+00:00")
    el, az = elevation_azimuth(np.asarray(r["lamp_placed"]))
    est_az = elevation_azimuth(np.asarray(r["sun_movie"]))[1]
    assert abs(el - sol.elevation_deg) < 0.05 and abs((az - est_az + 180) % 360 - 180) < 0.05
    assert abs((p["north_deg"] - (est_az - sol.azimuth_deg)) % 360) < 0.05 or \
        abs((p["north_deg"] - (est_az - sol.azimuth_deg)) % 360 - 360) < 0.05
    assert "below the horizon" in r["run_night"]["error"]
    assert angular_error_deg(r["lamp_after_night"], r["lamp_placed"]) < 1e-6


def test_error_paths_report_and_change_nothing(built, tmp_path):
    r = drive(built, "errors", tmp_path)
    assert "no movie clip" in r["no_clip"]["error"]
    assert "fewer than" in r["short"]["error"]
    assert "nope" in r["bad_name"]["error"]
    assert "not a valid ONNX" in r["bad_model"]["error"]
    assert "does not exist" in r["missing_model"]["error"]
    assert "missing" in r["missing_frame"]["error"]
    assert r["after"] == r["before"] and r["has_result"] is False


def test_an_unoriented_solve_is_leveled_from_the_footage_and_said(built, tmp_path):
    """Cameras relative to the first one (no floor set), on a clip that starts at scene frame 101: the sun is
    found about the footage's own up and set in the solve's frame, no worse than 10 deg beyond the answer with
    the true poses, and the status says the solve was not oriented."""
    r = drive(built, "unoriented", tmp_path)
    assert r["run"] == {"result": ["FINISHED"]}, r["run"]
    R0 = np.asarray(r["R0"])
    cli = cli_estimate(built[1], tmp_path, "--poses", str(built[1] / "poses.json"), "--method", "fused")
    lamp_world = R0 @ np.asarray(r["lamp"])  # the solve's frame is the first camera's
    assert angular_error_deg(lamp_world, cli["sun_world"]) < 10.0
    assert "not oriented" in r["props"]["pose_source"] and "Set Floor" in r["props"]["warning"]
    assert "poses: scene camera animation; not oriented" in r["props"]["status"]


def test_a_real_camera_solve_through_every_pose_source(built, tmp_path):
    """Detect, track and solve a rendered walk in Blender, then read its poses as the add-on does: an unoriented
    solve is found unoriented and leveled to within a few degrees of the true tilt; a perfectly oriented one
    (the camera's own transform, as Set Floor sets it) matches the true poses within 3 deg, through the raw
    reconstruction and through the Camera Solver constraint; a plate starting at scene frame 101 works."""
    import subprocess

    walk = tmp_path / "walk"
    r = subprocess.run([sys.executable, "-c", f"import sys; sys.path.insert(0, {str(DRIVER.parent)!r}); "
                        f"from solve_footage import build_walk; build_walk({str(walk)!r})"],
                       capture_output=True, text=True, timeout=600,
                       env={**os.environ, "BLENDER_USER_RESOURCES": str(tmp_path / "bu")})
    assert r.returncode == 0, r.stderr[-2000:]
    res = drive((built[0], walk), "solve", tmp_path)
    assert res["solve"]["valid"] and res["solve"]["error_px"] < 2.0 and res["solve"]["cameras"] == 24, res["solve"]
    un = res["unoriented"]
    assert un["source"].startswith("camera solve (reconstruction") and un["leveled"] and un["tilt"] > 80
    assert un["verdict"] is True and res["oriented"]["verdict"] is False
    assert max(un["rel_err"]) < 3.0, un["rel_err"]  # the solve's own rotations
    assert np.median(un["tilt_err"]) < 4.0  # the average camera taken as level: the walk pitches +-2 deg
    assert max(res["oriented"]["abs_err"]) < 3.0
    assert res["constraint"]["source"] == "camera solve (Camera Solver constraint)"
    assert max(res["constraint"]["abs_err"]) < 3.0
    assert max(res["start101"]) < 3.0
    assert "lacks scene frames [100]" in res["outside"] and "101-124" in res["outside"]


def test_sun_from_shadow_sets_the_lamp_from_three_points(built, tmp_path):
    from datagen.shadow_plate import render_plate, sample_plate

    plate = sample_plate(np.random.default_rng(3))
    folder = render_plate(plate, tmp_path / "plate", samples=4)
    r = drive((built[0], folder), "shadow", tmp_path)
    assert r["run"] == {"result": ["FINISHED"]}, r["run"]
    assert angular_error_deg(r["lamp"], r["truth"]) < 2.0  # exact clicks
    p = r["props"]
    assert p["cues_summary"] == "shadow 1.00" and 0.5 < p["shadow_sigma_deg"] < 6 and p["confidence"] > 0.9
    assert p["pose_source"] == "static camera" and "from a shadow on image.png" in p["status"]
    assert not p["warning"]
    assert "horizon" in r["bad"]["error"] and r["lamp_after_bad"] == r["lamp"]
    assert "give base, top and tip" in r["none"]["error"]


def test_unregister_leaves_nothing(built, tmp_path):
    r = drive(built, "unregister", tmp_path)
    assert r["scene_prop"] is False and r["classes"] == [] and r["ops"] is False


def test_wheels_come_from_the_cache_once_fetched(tmp_path, monkeypatch):
    from importlib.metadata import version

    from blender_addon import build

    py = f"{sys.version_info.major}.{sys.version_info.minor}"
    for pkg in build.WHEEL_PACKAGES:  # a cache as a first build leaves it
        slot = tmp_path / "cache" / f"{py}-linux-x64" / f"{pkg}-{version(pkg)}"
        slot.mkdir(parents=True)
        (slot / f"{pkg.replace('-', '_')}-{version(pkg)}-py3-none-any.whl").write_bytes(b"wheel")

    def no_pip(*a, **k):
        raise AssertionError("pip was called although the cache holds every wheel")

    monkeypatch.setattr(build.subprocess, "run", no_pip)
    dest = tmp_path / "dest"
    dest.mkdir()
    names = build.download_wheels(dest, [py], ["linux-x64"], cache=tmp_path / "cache")
    assert len(names) == len(build.WHEEL_PACKAGES) and sorted(p.name for p in dest.iterdir()) == names
