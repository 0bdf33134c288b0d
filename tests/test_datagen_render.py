"""datagen through real Blender (pip bpy): tiny renders, 64x64 at 4 samples."""

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml

from datagen.check import check_dataset, geometry_mask
from datagen.config import load_config
from datagen.render import render_dataset
from estimator.core.geometry import angular_error_deg
from estimator.exr import read_exr

pytestmark = pytest.mark.slow  # Blender, training or the add-on: left out of `make test-fast`

TINY = "image: {width: 64, height: 64, samples: 4}\n"


def _cfg(tmp_path, text):
    p = tmp_path / "cfg.yaml"
    p.write_text(text)
    return load_config(p)


def _files(root):
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


@pytest.fixture(scope="module")
def primitive_ds(tmp_path_factory):
    root = tmp_path_factory.mktemp("prim")
    cfg = _cfg(root, "scene: {kind: primitive, objects: [3, 5]}\n" + TINY)
    rep = render_dataset(cfg, root / "ds", count=3, seed=11, progress=False)
    assert not rep.failed and len(rep.rendered) == 3
    return cfg, root / "ds"


def test_triplet_layout_and_check(primitive_ds):
    cfg, ds = primitive_ds
    meta = yaml.safe_load((ds / "dataset.yaml").read_text())
    assert meta["seed"] == 11 and meta["count"] == 3 and meta["config"]["scene"]["kind"] == "primitive"
    assert "sunlit_version" in meta
    for view in ("ref", "same_albedo", "same_shading"):
        d = ds / "triplet_000000" / view
        for f in ("image.exr", "albedo.exr", "shading.exr", "normal.exr", "depth.exr", "image.png", "meta.json"):
            assert (d / f).is_file(), f
    m = json.loads((ds / "triplet_000000/ref/meta.json").read_text())
    for key in ("sun_world", "sun_camera", "R_world_from_camera", "hfov_deg", "sky", "seed"):
        assert key in m
    lm = m["sky"]["lalonde_matthews"]
    assert sum(len(v) if isinstance(v, list) else 1 for v in lm.values()) == 11  # the 11 LM parameters
    rep = check_dataset(ds)
    assert rep.ok, rep.text()
    assert max(rep.figures["image vs albedo*shading (relative)"]) < 1e-3
    assert not (ds / ".tmp").exists()


def test_triplet_sharing(primitive_ds):
    _, ds = primitive_ds
    t = ds / "triplet_000001"
    a1, a2, a3 = (read_exr(t / v / "albedo.exr") for v in ("ref", "same_albedo", "same_shading"))
    s1, s2, s3 = (read_exr(t / v / "shading.exr") for v in ("ref", "same_albedo", "same_shading"))
    assert np.array_equal(a1, a2) and not np.allclose(a1, a3)
    geo = geometry_mask(a1)
    d13 = np.abs(s1 - s3)[geo].mean() / s1[geo].mean()
    d12 = np.abs(s1 - s2)[geo].mean() / s1[geo].mean()
    assert d13 < 0.1 < d12


def test_check_finds_a_broken_sample(primitive_ds, tmp_path):
    _, ds = primitive_ds
    bad = tmp_path / "bad"
    shutil.copytree(ds, bad)
    (bad / "triplet_000002/same_albedo/albedo.exr").write_bytes(b"not an exr")
    m = bad / "triplet_000000/ref/meta.json"
    meta = json.loads(m.read_text())
    meta["sun_camera"] = [1.0, 0.0, 0.0]
    m.write_text(json.dumps(meta))
    rep = check_dataset(bad)
    assert not rep.ok
    assert any("albedo.exr unreadable" in p for p in rep.problems["triplet_000002/same_albedo"])
    assert any("sun_camera" in p for p in rep.problems["triplet_000000/ref"])
    out = subprocess.run([sys.executable, "-m", "estimator.cli", "render", "--check", str(bad)], capture_output=True, text=True)
    assert out.returncode == 1 and "triplet_000002/same_albedo" in out.stdout


def test_shards_and_resume_reproduce_the_same_samples(primitive_ds, tmp_path):
    cfg, ds = primitive_ds
    other = tmp_path / "sharded"
    render_dataset(cfg, other, count=3, seed=11, shard=(1, 2), progress=False)
    assert sorted(p.name for p in other.glob("triplet_*")) == ["triplet_000001"]
    render_dataset(cfg, other, count=3, seed=11, shard=(0, 2), progress=False, resume=True)
    assert _files(other) == _files(ds)
    for rel in _files(ds):
        if rel.endswith("meta.json"):
            a, b = json.loads((ds / rel).read_text()), json.loads((other / rel).read_text())
            a.pop("render"), b.pop("render")
            assert a == b, rel
        elif rel.endswith(".exr") and "albedo" in rel:
            assert np.array_equal(read_exr(ds / rel), read_exr(other / rel)), rel
    # resume after a "kill": a missing sample and a half-written temp folder
    shutil.rmtree(other / "triplet_000002")
    (other / ".tmp" / "triplet_000002.dead").mkdir(parents=True)
    rep = render_dataset(cfg, other, count=3, seed=11, resume=True, progress=False)
    assert [r["index"] for r in rep.rendered] == [2] and rep.skipped == 2
    assert _files(other) == _files(ds)
    with pytest.raises(Exception, match="--resume"):
        render_dataset(cfg, other, count=3, seed=11, progress=False)


def test_label_check_direct_light_follows_n_dot_l(tmp_path):
    """Recover the sun from normal and Diffuse Direct passes alone; it must match meta's sun_camera."""
    cfg = _cfg(tmp_path, "scene: {kind: primitive, objects: [5, 7], texture_probability: 0.0}\n"
                         "sky: {strength: 0.0, sun_visible: false}\nsun: {angle_deg: [0.1, 0.1], elevation_deg: [20, 60]}\n"
                         "image: {width: 96, height: 96, samples: 8, light_bounces: 0}\n")
    # with no bounces and no sky, shading = Diffuse Direct = sun irradiance * max(0, n . l) on lit pixels
    render_dataset(cfg, tmp_path / "lbl", count=2, seed=3, progress=False)
    for t in ("triplet_000000", "triplet_000001"):
        d = tmp_path / "lbl" / t / "ref"
        meta = json.loads((d / "meta.json").read_text())
        n = read_exr(d / "normal.exr")[..., :3].reshape(-1, 3)
        direct = read_exr(d / "shading.exr")[..., 1].ravel()  # no bounces: shading is Diffuse Direct
        geo = geometry_mask(read_exr(d / "albedo.exr"), read_exr(d / "depth.exr")).ravel()
        lit = geo & (direct > 0.05 * direct[geo].max())
        sol, *_ = np.linalg.lstsq(n[lit], direct[lit], rcond=None)
        for _ in range(2):  # drop penumbra pixels that do not fit, refit
            keep = np.abs(n[lit] @ sol - direct[lit]) < 0.02 * direct[lit].max()
            sol, *_ = np.linalg.lstsq(n[lit][keep], direct[lit][keep], rcond=None)
        assert angular_error_deg(sol, meta["sun_camera"]) < 1.0, t


def test_sequence_and_panorama(tmp_path):
    seq = _cfg(tmp_path, "scene: {kind: realistic}\noutput: {kind: sequence, frames: 3, path: driving}\n"
                         "image: {width: 48, height: 32, samples: 2, normal: false}\n")
    render_dataset(seq, tmp_path / "seq", count=1, seed=0, progress=False)
    poses = json.loads((tmp_path / "seq/seq_000000/poses.json").read_text())
    assert len(poses["frames"]) == 3 and 50 <= poses["hfov_deg"] <= 80
    assert all((tmp_path / "seq/seq_000000" / f["image"]).is_file() for f in poses["frames"])
    rep = check_dataset(tmp_path / "seq")
    assert rep.ok, rep.text()
    pano = _cfg(tmp_path, "output: {kind: panorama, panorama_width: 64}\nimage: {samples: 2}\n")
    render_dataset(pano, tmp_path / "pano", count=1, seed=0, progress=False)
    img = read_exr(tmp_path / "pano/pano_000000/image.exr")
    assert img.shape[:2] == (32, 64)
    assert check_dataset(tmp_path / "pano").ok


def test_render_cli_errors(tmp_path):
    run = [sys.executable, "-m", "estimator.cli", "render"]
    out = subprocess.run(run + ["--preset", "primitive"], capture_output=True, text=True)
    assert out.returncode == 2 and "--out" in out.stderr
    (tmp_path / "junk.txt").write_text("x")
    out = subprocess.run(run + ["--preset", "primitive", "--out", str(tmp_path), "--count", "1"], capture_output=True, text=True)
    assert out.returncode == 2 and "not empty" in out.stderr and "Traceback" not in out.stderr


def test_clouds_render_and_are_recorded(tmp_path):
    cfg = _cfg(tmp_path, "sky: {cloud_probability: 1.0, cloud_coverage: [0.5, 0.5]}\noutput: {kind: panorama, panorama_width: 64}\n"
                         "image: {samples: 2}\n")
    render_dataset(cfg, tmp_path / "c", count=1, seed=0, progress=False)
    meta = json.loads((tmp_path / "c/pano_000000/meta.json").read_text())
    assert meta["sky"]["clouds"]["coverage"] == 0.5 and meta["sky"]["clouds"]["brightness"] > 0
    clear = _cfg(tmp_path, "output: {kind: panorama, panorama_width: 64}\nimage: {samples: 2}\n")
    render_dataset(clear, tmp_path / "k", count=1, seed=0, progress=False)
    a, b = read_exr(tmp_path / "c/pano_000000/image.exr"), read_exr(tmp_path / "k/pano_000000/image.exr")
    sky = np.zeros(a.shape[:2], bool)
    sky[:12] = True  # upper rows: sky
    assert np.abs(a[sky] - b[sky]).mean() > 0.05 * b[sky].mean()  # the clouds changed the sky


def test_two_workers_render_the_same_samples(primitive_ds, tmp_path):
    cfg, ds = primitive_ds
    rep = render_dataset(cfg, tmp_path / "w2", count=3, seed=11, workers=2, progress=False)
    assert not rep.failed and len(rep.rendered) == 3
    assert _files(tmp_path / "w2") == _files(ds)
    for rel in _files(ds):
        if rel.endswith("albedo.exr") or rel.endswith("normal.exr"):
            assert np.array_equal(read_exr(ds / rel), read_exr(tmp_path / "w2" / rel)), rel


def test_user_meshes_are_scattered_in(tmp_path):
    import trimesh

    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.annulus(r_min=0.3, r_max=0.6, height=0.4).export(meshes / "ring.obj")
    trimesh.creation.capsule(height=1.0, radius=0.3).export(meshes / "pill.ply")
    cfg = _cfg(tmp_path, f"scene: {{kind: primitive, user_meshes: '{meshes}', user_mesh_count: [2, 2]}}\n" + TINY)
    render_dataset(cfg, tmp_path / "u", count=1, seed=0, progress=False)
    meta = json.loads((tmp_path / "u/triplet_000000/ref/meta.json").read_text())
    assert meta["scene"]["roles"]["user"] == 2
    with pytest.raises(Exception, match="scene.user_meshes"):
        _cfg(tmp_path, "scene: {user_meshes: /no/such/folder}\n" + TINY)


def test_check_counts_against_dataset_yaml(primitive_ds, tmp_path):
    """A dataset that lost a sample or holds a half-written one fails --check, naming what is wrong."""
    _, ds = primitive_ds
    copy = tmp_path / "ds"
    shutil.copytree(ds, copy)
    shutil.rmtree(copy / "triplet_000001")
    (copy / ".tmp" / "triplet_000002.x1y2").mkdir(parents=True)
    r = subprocess.run([sys.executable, "-m", "estimator.cli", "render", "--check", str(copy)],
                       capture_output=True, text=True)
    assert r.returncode == 1, r.stdout
    assert "1 of 3 samples missing" in r.stdout and "indices 1" in r.stdout
    assert "half-written" in r.stdout and "triplet_000002.x1y2" in r.stdout
    ok = subprocess.run([sys.executable, "-m", "estimator.cli", "render", "--check", str(ds)],
                        capture_output=True, text=True)
    assert ok.returncode == 0, ok.stdout


def test_ctrl_c_stops_a_render_within_seconds_and_resume_completes_it(tmp_path):
    import signal
    import time

    cfg = tmp_path / "c.yaml"
    cfg.write_text("scene: {kind: primitive, objects: [3, 5]}\nimage: {width: 96, height: 96, samples: 16}\n")
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "estimator.cli", "render", str(cfg), "--out", str(out), "--count", "6", "--seed", "5"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t_end = time.time() + 180
    while not (out / "triplet_000000").exists() and time.time() < t_end and p.poll() is None:
        time.sleep(0.2)
    assert (out / "triplet_000000").exists(), p.communicate()
    t0 = time.time()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert time.time() - t0 < 10.0
    assert "Traceback" not in err and "interrupted" in err
    done = sorted(d.name for d in out.iterdir() if d.name.startswith("triplet_"))
    assert 1 <= len(done) < 6  # stopped early; every sample outside .tmp/ is whole (checked below)
    r = subprocess.run(cmd + ["--resume"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    chk = subprocess.run([sys.executable, "-m", "estimator.cli", "render", "--check", str(out)],
                         capture_output=True, text=True)
    assert chk.returncode == 0, chk.stdout
    assert "checked 6 samples: OK" in chk.stdout


def test_scattering_sky_bake_puts_the_bright_sky_under_the_sun():
    """Blender's MULTIPLE_SCATTERING sky baked to an equirectangular image: the brightest sky lies at the sun's
    azimuth (sun_rotation = atan2(dx, dy)), in the layout of estimator.core.sky.equirect_directions."""
    from datagen import blender_scene as bs
    from estimator.core.geometry import elevation_azimuth, sun_vector
    from estimator.core.sky import equirect_directions, luminance

    d = equirect_directions(128)
    for el, az in ((20.0, 100.0), (8.0, 250.0), (45.0, 10.0)):
        img = bs.bake_scattering_sky("MULTIPLE_SCATTERING", sun_vector(el, az), 128)
        assert img.shape == (64, 128, 3) and np.isfinite(img).all()
        y = np.where(d[..., 2] > 0, luminance(img), 0)
        _, az_peak = elevation_azimuth(d[np.unravel_index(np.argmax(y), y.shape)])
        assert abs((float(az_peak) - az + 180) % 360 - 180) < 8.0, (el, az, az_peak)


def test_park_sequence_under_a_scattering_sky_with_the_sun_in_view(tmp_path):
    cfg = _cfg(tmp_path, "scene: {kind: park}\n"
                         "sky: {model: multiple_scattering, cloud_probability: 1.0}\n"
                         "sun: {elevation_deg: [5, 10]}\n"
                         "camera: {sun_in_view_probability: 1.0}\n"
                         "output: {kind: sequence, frames: 2, path: static}\n"
                         "pipeline: {per_sequence: true, bloom: [0.01, 0.01], tone: [aces]}\n"
                         "image: {width: 64, height: 48, samples: 4, normal: false, depth: false}\n")
    rep = render_dataset(cfg, tmp_path / "ds", count=1, seed=21, progress=False)
    assert not rep.failed, rep.failed
    seq = tmp_path / "ds" / "seq_000000"
    poses = json.loads((seq / "poses.json").read_text())
    assert poses["path"] == "static" and poses["sun_in_view"] is True
    m0 = json.loads((seq / "frame_00/meta.json").read_text())
    m1 = json.loads((seq / "frame_01/meta.json").read_text())
    assert m0["sky"]["model"] == "multiple_scattering" and m0["sky"]["sun_strength"] > 0
    assert m0["scene"]["kind"] == "park" and m0["sky"]["clouds"] is not None
    assert m0["camera_pipeline"]["tone"] == m1["camera_pipeline"]["tone"] == "aces"  # one camera per shot
    assert m0["R_world_from_camera"] == m1["R_world_from_camera"]
    c = np.asarray(m0["sun_camera"])  # the sun is in front of the camera, inside the field of view
    assert c[2] < 0 and abs(np.degrees(np.arctan2(c[0], -c[2]))) < m0["hfov_deg"] / 2
    assert check_dataset(tmp_path / "ds").ok


def test_sequence_frames_keep_the_synced_scene_and_give_the_same_pixels(tmp_path, monkeypatch):
    """A sequence keeps Cycles' synced scene between frames (only the camera moves): bit for bit the pixels
    of re-syncing every frame, without the world's re-sync on the later frames."""
    from datagen import blender_scene as bs

    cfg = _cfg(tmp_path, "scene: {kind: park}\nsky: {model: multiple_scattering}\n"
                         "output: {kind: sequence, frames: 3, path: random}\n"
                         "image: {width: 48, height: 32, samples: 2, normal: false, depth: false}\n")
    assert not render_dataset(cfg, tmp_path / "kept", count=1, seed=5, progress=False).failed
    setup = bs.setup_render
    monkeypatch.setattr(bs, "setup_render", lambda scene, *a, **k: setup(scene, *a, **{**k, "persistent": False}))
    assert not render_dataset(cfg, tmp_path / "fresh", count=1, seed=5, progress=False).failed
    sync = {}
    for run in ("kept", "fresh"):
        seq = tmp_path / run / "seq_000000"
        sync[run] = [json.loads((seq / f"frame_{k:02d}/timings.json").read_text())["cycles_sync_s"] for k in range(3)]
    for k in range(3):
        for name in ("image.exr", "albedo.exr", "shading.exr"):
            a = read_exr(tmp_path / "kept/seq_000000" / f"frame_{k:02d}" / name)
            assert np.array_equal(a, read_exr(tmp_path / "fresh/seq_000000" / f"frame_{k:02d}" / name)), (k, name)
    assert max(sync["kept"][1:]) < min(sync["fresh"][1:]), sync


def test_the_same_seed_gives_byte_identical_metadata(tmp_path):
    cfg = _cfg(tmp_path, "scene: {kind: primitive, objects: [2, 3]}\n" + TINY)
    for name in ("a", "b"):
        assert not render_dataset(cfg, tmp_path / name, count=1, seed=4, progress=False).failed
    for view in ("ref", "same_albedo", "same_shading"):
        ma = (tmp_path / "a/triplet_000000" / view / "meta.json").read_bytes()
        assert ma == (tmp_path / "b/triplet_000000" / view / "meta.json").read_bytes()
        t = json.loads((tmp_path / "a/triplet_000000" / view / "timings.json").read_text())
        assert t["cycles_total_s"] > 0


def test_a_gpu_request_without_a_gpu_falls_back_and_renders_the_same_sample(primitive_ds, tmp_path, capfd):
    """The device changes where Cycles runs, never the scene, the sun or the labels: here (no GPU) the gpu
    request warns, renders on the CPU, and gives the same files as the CPU render of the same seed."""
    from datagen import blender_scene as bs

    if bs.select_device("gpu")[0] == "GPU":
        pytest.skip("this machine has a GPU: the fallback cannot be shown here")
    cfg, ref = primitive_ds
    rep = render_dataset(cfg, tmp_path / "gpu", count=1, seed=11, progress=False, device="gpu")
    assert not rep.failed
    assert "no OPTIX/CUDA" in capfd.readouterr().err
    a, b = ref / "triplet_000000", tmp_path / "gpu" / "triplet_000000"
    for meta in sorted(a.rglob("meta.json")):
        assert meta.read_bytes() == (b / meta.relative_to(a)).read_bytes()  # scene, sun, labels
    assert json.loads(next(b.rglob("timings.json")).read_text())["device"] == "cpu"
    x, y = read_exr(next(a.rglob("image.exr"))), read_exr(b / next(a.rglob("image.exr")).relative_to(a))
    assert np.abs(x - y).mean() <= 0.02 * max(float(np.abs(x).mean()), 1e-6)  # within noise (identical on CPU)
