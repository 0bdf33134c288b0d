"""Pure parts of datagen: configuration, scene sampling, lighting, camera pipeline (no Blender)."""

from pathlib import Path

import numpy as np
import pytest

from datagen import scenes
from datagen.config import RenderConfig, load_config, preset_names
from datagen.lighting import sample_lighting
from datagen.render import parse_shard, sample_rngs
from estimator import config as cfgmod
from estimator.core import camera_pipeline
from estimator.core.errors import InputError
from estimator.core.geometry import angular_error_deg, camera_yaw_deg, elevation_azimuth


def test_presets_exist_and_resolve():
    assert {"primitive", "realistic", "sequence", "panorama"} <= set(preset_names())
    for name in preset_names():
        cfg = load_config(preset=name)
        assert isinstance(cfg, RenderConfig)
    assert load_config(preset="sequence").output.kind == "sequence"


def test_yaml_over_defaults_and_unknown_keys(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("scene: {kind: realistic}\nimage: {width: 64}\n")
    cfg = load_config(p)
    assert cfg.scene.kind == "realistic" and cfg.image.width == 64 and cfg.image.height == 288
    p.write_text("image: {widht: 64}\n")
    with pytest.raises(InputError, match="image.widht"):
        load_config(p)
    p.write_text("sky: {model: nishita}\n")
    with pytest.raises(InputError, match="sky.model"):
        load_config(p)
    p.write_text("sun: {elevation_deg: [50, 10]}\n")
    with pytest.raises(InputError, match="sun.elevation_deg"):
        load_config(p)
    with pytest.raises(InputError, match="--preset"):
        load_config(preset="nope")


def test_a_variant_recipe_names_only_what_it_changes(tmp_path):
    (tmp_path / "a.yaml").write_text("scene: {kind: realistic}\nimage: {width: 64, height: 32}\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\nimage: {width: 96}\n")
    cfg = load_config(tmp_path / "b.yaml")
    assert cfg.scene.kind == "realistic" and cfg.image.width == 96 and cfg.image.height == 32
    (tmp_path / "a.yaml").write_text("base: b.yaml\n")
    with pytest.raises(InputError, match="includes itself"):
        load_config(tmp_path / "b.yaml")
    (tmp_path / "c.yaml").write_text("base: nowhere.yaml\n")
    with pytest.raises(InputError, match="no such configuration file"):
        load_config(tmp_path / "c.yaml")
    # the committed soup member resolves to its base recipe with another seed
    recipes = Path(__file__).resolve().parents[1] / "estimator" / "recipes"
    member = cfgmod.read_yaml(recipes / "finetune-e2e-compact-v2-seed1.yaml")
    assert member == {**cfgmod.read_yaml(recipes / "finetune-e2e-compact-v2.yaml"), "seed": 1}


def test_every_committed_estimator_recipe_loads():
    """A recipe that a make target names must resolve (its base, its keys, its types) before hours are spent."""
    from estimator import train_e2e, train_single

    folder = Path(__file__).resolve().parents[1] / "estimator" / "recipes"
    recipes = sorted(folder.glob("*.yaml"))
    assert len(recipes) >= 10
    for p in recipes:
        if "panoramas" in p.name or "sequences" in p.name:
            load_config(p)
        elif "e2e" in p.name:
            assert train_e2e.load_train_config(p).frames >= 1
        else:
            assert train_single.load_train_config(p).epochs >= 1
    assert train_single.load_train_config(folder / "finetune-compact-v2-seed1.yaml").seed == 1


def test_recipes_start_from_the_recorded_lineage_and_never_from_docs():
    """Fine-tunes start from files beside the assets whose bytes SHA256SUMS records, not from report folders:
    the docs are no build input, and a recipe gives the same run after newer networks ship."""
    import hashlib

    from estimator import train_e2e, train_single

    root = Path(__file__).resolve().parents[1]
    sums = {}
    for f in (root / "estimator" / "assets").rglob("SHA256SUMS"):
        for line in f.read_text().splitlines():
            digest, name = line.split()
            sums[(f.parent / name).resolve()] = digest
    starts = set()
    for p in sorted((root / "estimator" / "recipes").glob("*.yaml")):
        if "panoramas" in p.name or "sequences" in p.name:
            continue
        cfg = (train_e2e if "e2e" in p.name else train_single).load_train_config(p)
        if cfg.init_from:
            assert not cfg.init_from.startswith("docs/"), (p.name, cfg.init_from)
            assert cfg.init_from.startswith("estimator/assets/lineage/") or cfg.init_from.startswith(
                "estimator/assets/v1/"), (p.name, cfg.init_from)  # never the shipped files, which change
            path = (root / cfg.init_from).resolve()
            assert path in sums, (p.name, cfg.init_from)
            assert hashlib.sha256(path.read_bytes()).hexdigest() == sums[path]
            assert path.with_suffix(".json").is_file()  # init_from needs the card beside the weights
            starts.add(path.name)
    assert {"sunnet-finetune-v2.onnx", "e2e-soup-v2.onnx", "sunnet-compact.onnx", "e2e-compact.onnx"} <= starts
    assert not list((root / "docs").rglob("*.onnx"))  # candidate weights left the tree


def test_resolved_config_roundtrips():
    cfg = load_config(preset="realistic")
    assert cfgmod.from_dict(RenderConfig, cfgmod.to_dict(cfg)) == cfg


def test_scene_sampling_is_deterministic_and_materials_resample_separately():
    a = scenes.realistic_scene(np.random.default_rng(5))
    b = scenes.realistic_scene(np.random.default_rng(5))
    assert a.summary() == b.summary()
    assert all(np.array_equal(x.vertices, y.vertices) for x, y in zip(a.objects, b.objects))
    roles = a.summary()["roles"]
    for role in ("building", "roof", "car", "tyre", "pole", "foliage", "terrain", "road", "sidewalk"):
        assert roles.get(role, 0) > 0, role
    m1 = scenes.resample_materials(a, np.random.default_rng(1))
    m3 = scenes.resample_materials(m1, np.random.default_rng(2))
    assert all(np.array_equal(x.vertices, y.vertices) for x, y in zip(m1.objects, m3.objects))
    assert sum(x.material != y.material for x, y in zip(m1.objects, m3.objects)) > len(m1.objects) * 0.9


def test_village_walks_keep_to_the_lane():
    """The held-out village: houses along a narrow lane, never in the training mix; a walk goes down the lane
    the way it looks, clear of every house, post and parked car at every pose (in the lane's own frame), and a
    walk turned to the sun is laid again down the lane, or left as drawn where the sun stands across it."""
    cfg = load_config(Path(__file__).resolve().parents[1] / "estimator/recipes/val-village-sequences.yaml")
    clearance = cfg.camera.clearance_m
    assert clearance > 0
    assert "village" not in scenes.VARIED_KINDS and "park" not in scenes.VARIED_KINDS
    turned = kept = 0
    for seed in range(16):
        rng = np.random.default_rng(seed)
        s = scenes.build_scene("village", rng)
        roles = s.summary()["roles"]
        assert s.kind == "village" and roles["building"] >= 10 and roles["roof"] >= 5
        _, drawn = scenes.camera_path(s, rng, cfg.camera, 8, kind="driving")
        sun_az = float(rng.uniform(0, 360))
        path, aimed = scenes.aim_at_sun(s, drawn, "driving", 20.0, sun_az, rng, clearance)
        boxes = scenes.obstacle_boxes(s)
        for p in (drawn, path):
            lane = scenes.to_clearance_frame(s, np.array([c.location[:2] for c in p]))
            assert np.abs(lane[:, 0]).max() <= s.street_half_width  # still in the lane after 8 steps
            assert all(scenes.is_clear(xy, boxes, clearance - 1e-6) for xy in lane)
            dx, dy = p[-1].location[0] - p[0].location[0], p[-1].location[1] - p[0].location[1]
            assert np.hypot(dx, dy) > 4.0
            walked = np.degrees(np.arctan2(dx, dy))  # down the lane the way the middle frame looks
            assert abs((walked - p[4].yaw_deg + 180) % 360 - 180) < 90
        off = abs((path[4].yaw_deg - scenes.lane_heading_deg(s, path[4].yaw_deg) + 180) % 360 - 180)
        if aimed:
            turned += 1
            assert off <= scenes.LANE_SUN_DEG
            assert abs((path[4].yaw_deg - sun_az + 180) % 360 - 180) <= path[4].hfov_deg / 3 + 1e-6
        else:
            kept += 1
            assert path == drawn
    assert turned and kept


def test_sun_visible_sees_roofs_and_frames():
    """In view means inside the frame and not hidden by the scene: a wall between the camera and a low sun
    hides it, the same sun over a lower wall or behind the camera does not count as hidden or in view."""
    wall = scenes.SceneObject("wall", "building", *scenes._box(10.0, 0.5, 6.0, cy=5.0))
    tris = scenes.scene_triangles(scenes.Scene("village", [wall]))
    assert tris.shape[1:] == (3, 3)
    sun = np.array([0.0, np.cos(np.radians(20)), np.sin(np.radians(20))])  # due north, 20 deg up
    ahead = scenes.CameraSpec((0.0, 0.0, 1.6), 0.0, 15.0, 0.0, 70.0)
    behind = scenes.CameraSpec((0.0, 0.0, 1.6), 180.0, 15.0, 0.0, 70.0)
    assert scenes.ray_blocked(ahead.location, sun, tris)
    assert scenes.sun_visible([ahead, behind], sun, 4 / 3, tris) == [False, False]
    low = scenes.scene_triangles(scenes.Scene("village", [scenes.SceneObject("w", "fence", *scenes._box(10.0, 0.5, 1.0, cy=5.0))]))
    assert not scenes.ray_blocked(ahead.location, sun, low)
    assert scenes.sun_visible([ahead, behind], sun, 4 / 3, low) == [True, False]
    # the same wall behind the camera (south): it meets a ray going south, not one going north (t > 0 only)
    back = scenes.scene_triangles(scenes.Scene("village", [scenes.SceneObject("w", "building", *scenes._box(10.0, 0.5, 6.0, cy=-5.0))]))
    assert scenes.ray_blocked(ahead.location, np.array([0.0, -1.0, 0.0]), back)
    assert not scenes.ray_blocked(ahead.location, np.array([0.0, 1.0, 0.0]), back)
    assert not scenes.ray_blocked(ahead.location, sun, back)


def test_aiming_leaves_other_paths_as_face_sun_turns_them():
    """Outside a village lane aim_at_sun is face_sun, and in every branch it draws the same random numbers,
    so the renders of the other families keep their paths and pipelines."""
    cfg = load_config(Path(__file__).resolve().parents[1] / "estimator/recipes/val-walk-sequences.yaml")
    for seed in range(4):
        s = scenes.build_scene("park", np.random.default_rng(seed))
        _, path = scenes.camera_path(s, np.random.default_rng(seed), cfg.camera, 8, kind="driving")
        a, b = np.random.default_rng(seed + 10), np.random.default_rng(seed + 10)
        aimed, turned = scenes.aim_at_sun(s, path, "driving", 20.0, 135.0, a, cfg.camera.clearance_m)
        assert turned and aimed == scenes.face_sun(path, 20.0, 135.0, b)
        assert a.random() == b.random()
    lane = scenes.build_scene("village", np.random.default_rng(0))
    _, walk = scenes.camera_path(lane, np.random.default_rng(0), cfg.camera, 8, kind="driving")
    for az in (lane.street_heading_deg, lane.street_heading_deg + 90.0):  # down the lane, across it
        a, b = np.random.default_rng(1), np.random.default_rng(1)
        scenes.aim_at_sun(lane, walk, "driving", 20.0, az, a, 0.5)
        scenes.face_sun(walk, 20.0, az, b)
        assert a.random() == b.random()


def test_primitive_scene_rests_on_ground():
    s = scenes.primitive_scene(np.random.default_rng(3), (6, 6))
    kinds = {o.name.split("_")[0] for o in s.objects[1:]}
    assert len(s.objects) == 7 and kinds <= {"cube", "sphere", "cylinder", "cone", "torus"}
    for o in s.objects[1:]:
        z = o.world_vertices()[:, 2]
        assert z.max() > 0 and z.min() <= 0 + 1e-9


def test_cameras_respect_config():
    cfg = load_config(preset="realistic")
    for seed in range(20):
        rng = np.random.default_rng(seed)
        s = scenes.build_scene("realistic" if seed % 2 else "primitive", rng)
        cam = scenes.sample_camera(s, rng, cfg.camera)
        R = cam.R_world_from_camera
        fwd = -R[:, 2]
        pitch = np.degrees(np.arcsin(fwd[2]))
        assert -10.0 - 1e-9 <= pitch <= 10.0 + 1e-9
        assert 50 <= cam.hfov_deg <= 80 and 1.4 <= cam.location[2] <= 2.2
        assert abs((camera_yaw_deg(R) - cam.yaw_deg + 180) % 360 - 180) < 1e-6
        kind, path = scenes.camera_path(s, rng, cfg.camera, 8)
        assert len(path) == 8 and kind in ("driving", "pan", "orbit")


def test_lighting_ties_sun_to_sky_and_records_lm():
    cfg = load_config(preset="primitive")
    l1 = sample_lighting(cfg, np.random.default_rng(0))
    l2 = sample_lighting(cfg, np.random.default_rng(1), avoid_sun=l1.sun_world)
    assert angular_error_deg(l1.sun_world, l2.sun_world) >= 25
    el, az = elevation_azimuth(l1.sun_world)
    assert 5 <= el <= 85 and l1.lm.vector().shape == (11,)
    assert l1.lm.sun_elevation_deg == pytest.approx(el)
    assert l1.sun_strength > 0 and l1.direct_to_diffuse >= 1.5


def test_sample_rngs_depend_only_on_seed_and_index():
    a = [g.random() for g in sample_rngs(7, 3)]
    b = [g.random() for g in sample_rngs(7, 3)]
    c = [g.random() for g in sample_rngs(7, 4)]
    assert a == b and a != c and len(set(a)) == len(a)


def test_parse_shard():
    assert parse_shard("1/3") == (1, 3) and parse_shard(None) == (0, 1)
    for bad in ("3/3", "a/b", "1"):
        with pytest.raises(InputError, match="--shard"):
            parse_shard(bad)


def test_camera_pipeline_deterministic_and_clips():
    cfg = load_config(preset="primitive").pipeline
    rng = np.random.default_rng(0)
    img = np.random.default_rng(1).uniform(0, 2, (32, 48, 3)).astype(np.float32)
    img[:4, :4] = 1e4  # the sun
    params = camera_pipeline.sample_params(cfg, rng)
    a = camera_pipeline.apply(img, params)
    b = camera_pipeline.apply(img, params)
    assert a.dtype == np.uint8 and a.shape == (32, 48, 3)
    assert np.array_equal(a, b)
    assert a[:3, :3].min() >= 235  # highlights clip to white (up to JPEG ringing)
    other = camera_pipeline.apply(img, {**params, "noise_seed": params["noise_seed"] + 1})
    assert not np.array_equal(a, other)


def test_develop_reapplies_a_camera_pipeline_deterministically(tmp_path):
    """--develop: every view's image.png comes again from its image.exr through the new pipeline; twice gives
    the same bytes; a config that differs outside 'pipeline' is refused by name."""
    import json

    import numpy as np
    import yaml

    from datagen.config import load_config
    from datagen.develop import develop_dataset
    from datagen.render import prepare_dataset
    from estimator.core.errors import InputError
    from estimator.exr import write_exr

    base = tmp_path / "base.yaml"
    base.write_text("output: {kind: sequence, frames: 2}\n")
    ds = tmp_path / "ds"
    prepare_dataset(load_config(base), ds, 2, 5, False, None)
    rng = np.random.default_rng(0)
    for s in range(2):
        for f in range(2):
            view = ds / f"seq_{s:06d}" / f"frame_{f:02d}"
            view.mkdir(parents=True)
            write_exr(view / "image.exr", (rng.random((24, 32, 3)) * 2).astype(np.float32))
            (view / "meta.json").write_text(json.dumps({"seed": 5, "camera_pipeline": None}))
    new = tmp_path / "new.yaml"
    new.write_text("output: {kind: sequence, frames: 2}\n"
                   "pipeline: {per_sequence: true, tone: [log], bloom: [0.01, 0.02], vignette: [0.1, 0.2]}\n")
    assert develop_dataset(load_config(new), ds, progress=False) == 4
    m0 = json.loads((ds / "seq_000000/frame_00/meta.json").read_text())["camera_pipeline"]
    m1 = json.loads((ds / "seq_000000/frame_01/meta.json").read_text())["camera_pipeline"]
    assert m0["tone"] == "log" and 0.01 <= m0["bloom"] <= 0.02
    assert {k: v for k, v in m0.items() if k != "noise_seed"} == {k: v for k, v in m1.items() if k != "noise_seed"}
    assert m0["noise_seed"] != m1["noise_seed"]  # one camera per shot, each frame its own noise
    first = (ds / "seq_000001/frame_01/image.png").read_bytes()
    develop_dataset(load_config(new), ds, progress=False)
    assert (ds / "seq_000001/frame_01/image.png").read_bytes() == first
    rec = yaml.safe_load((ds / "dataset.yaml").read_text())
    assert rec["developed"] is True and rec["config"]["pipeline"]["tone"] == ["log"]
    bad = tmp_path / "bad.yaml"
    bad.write_text("output: {kind: sequence, frames: 3}\n")
    with pytest.raises(InputError, match="output"):
        develop_dataset(load_config(bad), ds, progress=False)


def test_resume_takes_a_dataset_started_before_a_setting_existed_and_refuses_one_that_differs(tmp_path):
    import yaml

    from datagen.config import load_config
    from datagen.render import prepare_dataset
    from estimator.core.errors import InputError

    cfg = load_config(preset="panorama")
    ds = tmp_path / "ds"
    prepare_dataset(cfg, ds, 4, 7, False, None)
    rec = yaml.safe_load((ds / "dataset.yaml").read_text())
    del rec["config"]["image"]["world_map_resolution"]  # as written before the setting existed
    (ds / "dataset.yaml").write_text(yaml.safe_dump(rec))
    prepare_dataset(cfg, ds, 8, 7, True, None)  # the default it now has is what rendered it
    assert yaml.safe_load((ds / "dataset.yaml").read_text())["count"] == 8
    rec["config"]["image"]["world_map_resolution"] = 256
    (ds / "dataset.yaml").write_text(yaml.safe_dump(rec))
    with pytest.raises(InputError, match="another configuration"):
        prepare_dataset(cfg, ds, 8, 7, True, None)
