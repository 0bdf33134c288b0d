"""Camera rotations from the footage itself (estimator/registration.py) and ``sunlit estimate`` without poses:
rotation error against the true poses of committed rendered footage, motion detection, cuts refused, and the
JSON's pose_source and level-camera elevation."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from estimator.core.errors import InputError
from estimator.core.geometry import angular_error_deg, camera_pose, level_from_cameras
from estimator.registration import kabsch, register_frames

FOOTAGE = Path(__file__).parent / "data" / "footage"


def _seq(name):
    P = json.loads((FOOTAGE / name / "poses.json").read_text())
    frames = [np.asarray(Image.open(FOOTAGE / name / f["image"]).convert("RGB")) for f in P["frames"]]
    Rs = [np.asarray(f["R_world_from_camera"]) for f in P["frames"]]
    return frames, Rs, P["hfov_deg"], [f["image"] for f in P["frames"]]


def _rot_deg(R):
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))


def test_kabsch_recovers_a_rotation():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(50, 3))
    R = camera_pose(37.0, -12.0, 4.0)
    assert _rot_deg(kabsch(a, a @ R.T).T @ R) < 1e-4


@pytest.mark.parametrize("name", ["seq_000000", "seq_000002", "seq_000003"])
def test_rotations_of_rendered_footage_match_the_true_poses(name):
    frames, Rs, hfov, names = _seq(name)
    reg = register_frames(frames, [hfov] * len(frames), names)
    assert reg.moved
    step_err = [_rot_deg((Rs[i - 1].T @ Rs[i]).T @ (reg.poses[i - 1].T @ reg.poses[i])) for i in range(1, len(Rs))]
    assert np.median(step_err) < 2.0 and max(step_err) < 3.5, step_err  # measured: 0.4, 0.8, 1.5 / 0.6, 1.4, 2.4
    assert np.allclose(reg.poses[0], np.eye(3))


def test_a_static_camera_is_found_static_and_a_cut_is_refused():
    frames, _, hfov, names = _seq("seq_000000")
    still = register_frames([frames[0]] * 3, [hfov] * 3, ["a", "b", "c"])
    assert not still.moved and all(p["rotation_deg"] < 0.1 for p in still.pairs)
    other, *_ = _seq("seq_000003")
    with pytest.raises(InputError, match="cannot be registered"):
        register_frames([frames[0], other[0]], [hfov, hfov], ["shot1.png", "shot2.png"])


def test_level_from_cameras_only_for_an_unoriented_world():
    level = [camera_pose(y, 3.0) for y in (0, 10, 20)]
    assert level_from_cameras(level)[0] is None  # an oriented world: left as it is
    rel = [level[0].T @ R for R in level]  # the same cameras relative to the first (an unoriented solve)
    L, tilt = level_from_cameras(rel)
    assert tilt > 80
    up = np.mean([(L @ R)[:, 1] for R in rel], axis=0)
    assert angular_error_deg(up, [0, 0, 1]) < 1e-6


def _cli(*args):
    from cli_runner import run_cli

    return run_cli(["estimate", *args])


@pytest.mark.slow  # two four-stage estimates end to end (4 s); the registration itself is tested above
def test_estimate_without_poses_registers_a_moving_camera(tmp_path):
    frames, Rs, hfov, names = _seq("seq_000000")
    folder = tmp_path / "pan"
    folder.mkdir()
    for k, n in enumerate(names):
        shutil.copy(FOOTAGE / "seq_000000" / n, folder / f"frame_{k:02d}.png")
    out = tmp_path / "sun.json"
    r = _cli(folder, "--hfov", hfov, "--method", "four-stage", "--json", out)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert res["pose_source"] == "estimated from the footage"
    assert "the camera moved" in r.stderr and "above the horizon of the average camera" in res["elevation_reference"]
    assert len(res["registration"]["pairs"]) == len(names) - 1
    # the four-stage estimate turns each frame's answer by its pose and aggregates in a frame fixed by the
    # estimates: with the estimated poses it answers as with the true ones (the registration is what differs)
    ref = tmp_path / "ref.json"
    r = _cli(FOOTAGE / "seq_000000", "--poses", FOOTAGE / "seq_000000" / "poses.json", "--method", "four-stage",
             "--json", ref)
    assert r.returncode == 0, r.stderr
    posed = np.asarray(json.loads(ref.read_text())["sun_world"])
    assert angular_error_deg(Rs[0] @ np.asarray(res["sun_world"]), posed) < 10.0  # 7.0 measured
    # elevation_deg is the elevation above the footage's own horizon (the average camera's, refined by the
    # sky), near the true one; asin(z) of the first camera's frame would be far from it
    posed_el = json.loads(ref.read_text())["elevation_deg"]
    z_cam = float(np.degrees(np.arcsin(res["sun_world"][2])))
    assert abs(res["elevation_deg"] - posed_el) < 10.0 < abs(z_cam - posed_el)


def test_estimate_of_a_still_folder_is_static(tmp_path):
    frames, _, hfov, names = _seq("seq_000000")
    folder = tmp_path / "still"
    folder.mkdir()
    for k in range(3):
        shutil.copy(FOOTAGE / "seq_000000" / names[0], folder / f"f{k}.png")
    out = tmp_path / "sun.json"
    r = _cli(folder, "--hfov", hfov, "--method", "e2e", "--json", out)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    assert res["pose_source"] == "static (assumed)" and "no camera motion" in r.stderr


def _exif_photo(path, with_offset=True):
    im = Image.open(FOOTAGE / "seq_000000" / "frame_00" / "image.png").convert("RGB")
    exif = Image.Exif()
    exif.get_ifd(0x8825).update({1: "N", 2: (48.0, 51.0, 30.24), 3: "E", 4: (2.0, 17.0, 40.2),
                                 29: "2024:06:21", 7: (7.0, 30.0, 0.0)})
    sub = {0x9003: "2024:06:21 09:30:00", 0xA405: 28}
    if with_offset:
        sub[0x9011] = "+02:00"
    exif.get_ifd(0x8769).update(sub)
    im.save(path, exif=exif)
    return path


def test_exif_place_time_and_focal_length(tmp_path):
    from estimator.metadata import exif_metadata

    m = exif_metadata(_exif_photo(tmp_path / "a.jpg"))
    assert m["latitude"] == pytest.approx(48.8584, abs=1e-4) and m["longitude"] == pytest.approx(2.2945, abs=1e-4)
    assert m["time"] == "2024-06-21T09:30:00+02:00"
    # 28 mm equivalent on the 43.27 mm diagonal, for a 4:3 frame shown 320 wide: 2 atan(34.6 / 56) = 63.4 deg
    assert m["hfov_deg"] == pytest.approx(63.44, abs=0.01)
    m = exif_metadata(_exif_photo(tmp_path / "b.jpg", with_offset=False))
    assert m["time"] == "2024-06-21T07:30:00+00:00"  # without an offset, the GPS clock (UTC)
    assert exif_metadata(FOOTAGE / "seq_000000" / "frame_00" / "image.png") == {}
    # a portrait photo (stored landscape, shown turned a quarter): the narrow side is the width
    im = Image.open(tmp_path / "a.jpg")
    exif = im.getexif()
    exif[0x0112] = 6
    im.save(tmp_path / "c.jpg", exif=exif)
    assert exif_metadata(tmp_path / "c.jpg")["hfov_deg"] == pytest.approx(49.74, abs=0.01)
    # 65535 mm, a camera's "unknown": no field of view (it was once 0.03 deg, refused as if --hfov had said so)
    exif = Image.open(tmp_path / "a.jpg").getexif()
    exif.get_ifd(0x8769)[0xA405] = 65535
    Image.open(tmp_path / "a.jpg").save(tmp_path / "d.jpg", exif=exif)
    assert "hfov_deg" not in exif_metadata(tmp_path / "d.jpg")
    # a local clock without its offset, and no GPS clock: said as such, not as "records none"
    exif = Image.open(tmp_path / "b.jpg").getexif()
    exif.get_ifd(0x8825).clear()
    Image.open(tmp_path / "b.jpg").save(tmp_path / "e.jpg", exif=exif)
    m = exif_metadata(tmp_path / "e.jpg")
    assert "time" not in m and m["local_time"] == "2024-06-21T09:30:00"
    from cli_runner import run_cli

    r = run_cli(["estimate", tmp_path / "e.jpg", "--hfov", "60", "--location", "48.85,2.29",
                 "--place-time-from-footage"])
    assert r.returncode == 2 and "2024-06-21T09:30:00 without its UTC offset" in r.stderr, r.stderr
    # GPS 0, 0: a receiver's "no fix", not a place (once taken for the Gulf of Guinea)
    from estimator.metadata import footage_metadata

    exif = Image.open(tmp_path / "a.jpg").getexif()
    exif.get_ifd(0x8825).update({2: (0.0, 0.0, 0.0), 4: (0.0, 0.0, 0.0)})
    Image.open(tmp_path / "a.jpg").save(tmp_path / "f.jpg", exif=exif)
    m = footage_metadata(tmp_path / "f.jpg")
    assert "latitude" not in m and m["no_fix"] and m["time"] == "2024-06-21T09:30:00+02:00"
    r = run_cli(["estimate", tmp_path / "f.jpg", "--hfov", "60", "--place-time-from-footage"])
    assert r.returncode == 2 and "no fix" in r.stderr, r.stderr


def test_place_and_time_fix_the_elevation_and_give_north(tmp_path):
    from estimator.core.solar import solar_position

    d = FOOTAGE / "seq_000000"
    out = tmp_path / "sun.json"
    r = _cli(d, "--poses", d / "poses.json", "--method", "e2e", "--location", "48.8584,2.2945",
             "--time", "2024-06-21T09:30:00+02:00", "--json", out)
    assert r.returncode == 0, r.stderr
    res = json.loads(out.read_text())
    pos = solar_position(48.8584, 2.2945, "2024-06-21T09:30:00+02:00")
    assert res["elevation_deg"] == pytest.approx(pos.elevation_deg, abs=1e-6)
    assert float(np.degrees(np.arcsin(res["sun_world"][2]))) == pytest.approx(pos.elevation_deg, abs=1e-4)
    pl = res["placement"]
    assert (res["azimuth_deg"] - pl["north_deg"]) % 360 == pytest.approx(pos.azimuth_deg, abs=1e-6)
    # from a photo's EXIF: place, time and the field of view
    photo = _exif_photo(tmp_path / "p.jpg")
    r = _cli(photo, "--place-time-from-footage", "--method", "e2e", "--json", out)
    assert r.returncode == 0, r.stderr
    assert "from the footage's 35 mm equivalent focal length" in r.stderr
    assert json.loads(out.read_text())["placement"]["north_reference"] == "the first frame's view direction"
    # night is refused before any work, in words
    r = _cli(photo, "--location", "48.85,2.29", "--time", "2024-06-21T23:30:00+02:00")
    assert r.returncode == 2 and "below the horizon" in r.stderr
    r = _cli(photo, "--location", "48.85,2.29")
    assert r.returncode == 2 and "the time (--time) missing" in r.stderr


def test_the_sky_tilts_an_assumed_vertical_that_puts_it_below_the_horizon():
    """Frames of a camera pitched up 12 deg, taken as level: the sky's bottom falls below the assumed horizon,
    and the refinement tilts the vertical back toward the truth; a right vertical is left alone."""
    from estimator.core.geometry import rotation_x
    from estimator.core.horizon import refine_vertical, sky_below_share, sky_directions

    frames, Rs, hfov, _ = _seq("seq_000003")
    ups = np.mean([R[:, 1] for R in Rs], axis=0)
    true_up = np.array([0.0, 0.0, 1.0])
    sky = sky_directions(frames, Rs, [hfov] * len(frames))
    assert len(sky) > 200 and sky_below_share(sky, true_up) < 0.02
    up, info = refine_vertical(sky, true_up)
    assert np.allclose(up, true_up) and info["tilt_deg"] == 0.0
    # the same cameras, in a world turned 12 deg about the first camera's right axis: a wrong vertical
    wrong = rotation_x(12.0)
    sky_w = sky @ wrong.T
    assert sky_below_share(sky_w, true_up) > 0.02
    up, info = refine_vertical(sky_w, true_up)
    assert info["below_share_after"] <= 0.02 and 0 < info["tilt_deg"] <= 12.5
    assert angular_error_deg(up, wrong @ true_up) < angular_error_deg(true_up, wrong @ true_up)
    assert ups[2] > 0.9  # the committed footage is near level


def test_an_unoriented_world_is_told_from_a_camera_looking_down():
    """A camera at the identity is a solve's own frame; cameras leaning 40 deg are a camera looking down where
    their sky stays above the horizon, and a wrongly oriented world where it falls below."""
    from estimator.core.horizon import world_is_unoriented

    frames, Rs, hfov, _ = _seq("seq_000003")
    rel = [Rs[0].T @ R for R in Rs]
    assert world_is_unoriented(rel)[0] is True
    assert world_is_unoriented(Rs)[0] is False
    tilted = [camera_pose(0.0, -40.0), camera_pose(10.0, -42.0)]  # looking 40 deg down
    assert world_is_unoriented(tilted)[0] is None  # only the frames can tell
    from estimator.core.geometry import rotation_x

    wrong = [rotation_x(40.0) @ R for R in Rs]  # the same footage in a world turned 40 deg
    verdict, why = world_is_unoriented(wrong, frames, [hfov] * len(frames))
    assert verdict is True and "below the horizon" in why


@pytest.mark.slow  # encodes and decodes a video twice (2.3 s)
def test_a_moving_video_without_poses_is_registered(tmp_path):
    """A video's sampled frames are read again at the registration width and their rotations estimated."""
    import imageio.v3 as iio

    from estimator.footage import load_footage

    frames, Rs, hfov, _ = _seq("seq_000000")
    video = tmp_path / "pan.mp4"
    iio.imwrite(video, np.stack(frames), fps=8, plugin="FFMPEG", macro_block_size=8)
    fo = load_footage(video, None, hfov, warn=lambda m: None)
    assert fo.pose_source == "estimated from the footage" and len(fo.registration["pairs"]) == len(frames) - 1
    est = [fo.R_level_from_world.T @ R for R in fo.poses]  # back to the first frame's camera frame
    steps = [_rot_deg((Rs[i - 1].T @ Rs[i]).T @ (est[i - 1].T @ est[i])) for i in range(1, len(Rs))]
    assert np.median(steps) < 1.0 and max(steps) < 2.0, steps  # JPEG-like video coding: measured 0.2-0.6
