"""``sunlit render``: deterministic, resumable, atomic dataset rendering with one warm Blender per worker.

Sample ``i`` of a dataset with seed ``S`` draws everything from ``SeedSequence([S, i])``, so a sample is the
same whatever the shard split or worker count, and can be re-rendered alone. A sample (a triplet, a sequence
or a panorama) is written into ``DIR/.tmp/`` and renamed into place when complete.
"""

from __future__ import annotations

import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from estimator import config as _cfg
from estimator.core.errors import InputError
from estimator.dataset import SAMPLE_PREFIX, TRIPLET_VIEWS, sample_name  # noqa: F401  (the layout, as code)
from estimator.dataset import write_json as _write_json

from .config import RenderConfig


def code_version() -> str:
    from estimator import package_version as _version

    v = _version()
    try:
        sha = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent, capture_output=True,
                             text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=Path(__file__).parent,
                               capture_output=True, text=True, timeout=5).stdout.strip()
        if sha:
            v += f"+g{sha}" + (".dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return v


def sample_rngs(seed: int, index: int, n: int = 8) -> list[np.random.Generator]:
    """Independent generators for one sample: geometry, materials A, materials B, light A, light B, camera,
    pipeline, spare."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence([int(seed), int(index)]).spawn(n)]


def parse_shard(text: str | None) -> tuple[int, int]:
    if not text:
        return 0, 1
    try:
        k, n = (int(x) for x in text.split("/"))
    except ValueError as exc:
        raise InputError(f"--shard: expected K/N such as 0/4, got {text!r}") from exc
    if n < 1 or not 0 <= k < n:
        raise InputError(f"--shard: need 0 <= K < N, got {text!r}")
    return k, n


# ------------------------------------------------------------------------------------------ the renderer


class Renderer:
    """Renders samples inside one warm Blender (bpy) process."""

    def __init__(self, cfg: RenderConfig, threads: int = 0, device: str = "cpu"):
        from . import blender_scene as bs  # imports bpy

        self.bs = bs
        self.cfg = cfg
        self.threads = threads
        self.cycles_device, self.device, warning = bs.select_device(device)
        if warning:
            print(f"warning: {warning}", file=sys.stderr)
        from .scenes import list_user_meshes

        self.user_meshes = list_user_meshes(cfg.scene.user_meshes)

    # -- building blocks -------------------------------------------------------------------------------
    def _new_scene(self, width, height, passes, denoise, persistent=False):
        bs, c = self.bs, self.cfg
        scene = bs.reset_scene()
        bs.setup_render(scene, width, height, c.image.samples, passes=passes, denoise=denoise,
                        threads=self.threads, light_bounces=c.image.light_bounces,
                        filter_width_px=c.image.filter_width_px, device=self.cycles_device,
                        denoise_quality=c.image.denoise_quality, persistent=persistent)
        return scene

    def _apply_lighting(self, scene, light, tmpdir: Path):
        """Set the world and the lamp for ``light``; returns the light as applied (a scattering sky is baked
        first, and the lamp's strength and the LM record follow the baked sky's irradiance and zenith)."""
        bs = self.bs
        sun = light.sun_world
        if light.sky_model in ("multiple_scattering", "single_scattering"):
            from estimator.exr import write_exr

            from .lighting import rescale_to_sky

            img = bs.bake_scattering_sky(light.sky_model.upper(), sun, 512,
                                         aerosol_density=light.aerosol_density())
            light = rescale_to_sky(light, img)
            path = write_exr(tmpdir / f"sky_{os.getpid()}_{time.monotonic_ns()}.exr", img * light.sky_strength)
            bs.set_sky_image(scene, path, strength=1.0 if light.sky_strength > 0 else 0.0)
        elif light.sky_model == "lm":
            from estimator.core.sky import equirect_directions, preetham_relative_luminance
            from estimator.exr import write_exr

            d = equirect_directions(256)
            img = preetham_relative_luminance(d, sun, light.turbidity)[..., None] * np.asarray(light.lm.w_sky)
            path = write_exr(tmpdir / f"sky_{os.getpid()}_{time.monotonic_ns()}.exr", img)
            bs.set_sky_image(scene, path, strength=1.0 if light.sky_strength > 0 else 0.0)
        else:
            bs.set_sky_blender(scene, sun, light.turbidity, "PREETHAM" if light.sky_model == "preetham" else "HOSEK_WILKIE",
                               strength=light.sky_strength)
        occluder = None
        if light.clouds:
            c = light.clouds
            occluder = bs.add_clouds(scene.world, c["coverage"], c["scale"], c["brightness"], c["offset"])
        if light.sun_visible:
            bs.add_camera_sun(scene.world, sun, light.lm.w_sun, light.lm.beta, light.lm.kappa, occluder)
        bs.set_world_sampling(scene.world, self.cfg.image.world_map_resolution)
        lamp = scene.objects.get("Sun")
        if lamp is None:
            lamp = bs.add_sun_lamp(scene, sun, light.sun_strength, light.angle_deg, "Sun")
        else:
            bs.point_lamp(lamp, sun)
            lamp.data.energy = light.sun_strength
            lamp.data.angle = np.radians(light.angle_deg)
        lamp.data.color = light.sun_color
        return light

    def _render(self, scene, tmpdir: Path, tag: str) -> dict:
        path = tmpdir / f"render_{tag}.exr"
        t0 = time.perf_counter()
        self.bs.render(scene, path)
        if _STOP.is_set():  # Ctrl-C arrived while Cycles ran; stop here, outside Blender's code
            raise KeyboardInterrupt
        wall = time.perf_counter() - t0
        passes = self.bs.read_passes(path)
        header = passes.pop("__header__")
        path.unlink()

        def secs(key):
            v = str(header.get(f"cycles.ViewLayer.{key}", "0:0"))
            try:
                parts = [float(x) for x in v.split(":")]
                return sum(p * 60 ** i for i, p in enumerate(reversed(parts)))
            except ValueError:
                return float("nan")

        passes["__timing__"] = {"device": self.device, "render_call_s": wall, "cycles_render_s": secs("render_time"),
                                "cycles_sync_s": secs("synchronization_time"), "cycles_total_s": secs("total_time")}
        return passes

    def _write_view(self, folder: Path, passes: dict, cam, light, meta_extra: dict, pipeline_rng, panorama=False,
                    pipeline_params: dict | None = None):
        from PIL import Image

        from estimator.core.camera_pipeline import apply as apply_pipeline
        from estimator.core.camera_pipeline import linear_to_srgb_u8, sample_params
        from estimator.core.geometry import world_to_camera
        from estimator.exr import write_exr

        c = self.cfg
        folder.mkdir(parents=True, exist_ok=True)
        image = passes["Combined"][..., :3]
        write_exr(folder / "image.exr", image)
        if "DiffCol" in passes:
            write_exr(folder / "albedo.exr", passes["DiffCol"][..., :3])
            write_exr(folder / "shading.exr", passes["DiffDir"][..., :3] + passes["DiffInd"][..., :3])
            if c.image.normal and "Normal" in passes:
                n_cam = world_to_camera(passes["Normal"][..., :3], cam.R_world_from_camera).astype(np.float32)
                write_exr(folder / "normal.exr", n_cam)
            if c.image.depth and "Depth" in passes:
                write_exr(folder / "depth.exr", passes["Depth"][..., 0])
        if c.pipeline.enabled:
            params = sample_params(c.pipeline, pipeline_rng)
            if pipeline_params is not None:  # the sequence's one camera, this frame's own sensor noise
                params = {**pipeline_params, "noise_seed": params["noise_seed"]}
            png = apply_pipeline(image, params)
        else:
            params = None
            png = linear_to_srgb_u8(image)
        Image.fromarray(png).save(folder / "image.png")
        R = cam.R_world_from_camera
        sun = light.sun_world
        meta = {
            "sun_world": [float(x) for x in sun],
            "sun_camera": [float(x) for x in world_to_camera(sun, R)],
            "R_world_from_camera": np.asarray(R).tolist(),
            "hfov_deg": None if panorama else cam.hfov_deg,
            "projection": "equirectangular" if panorama else "perspective",
            "image_size": [int(image.shape[1]), int(image.shape[0])],
            "camera": cam.as_dict(),
            "sky": light.meta(),
            "camera_pipeline": params,
            "render": {"denoised": bool(c.image.denoise), "samples": int(c.image.samples),
                       **({"denoise_quality": c.image.denoise_quality} if c.image.denoise else {})},
            **meta_extra,
        }
        _write_json(folder / "meta.json", meta)  # the same seed gives the same bytes
        if passes.get("__timing__"):  # how long it took differs from run to run: kept apart
            _write_json(folder / "timings.json", passes["__timing__"])

    # -- samples ---------------------------------------------------------------------------------------
    def render_sample(self, out_dir: Path, seed: int, index: int) -> dict:
        """Render sample ``index`` into ``out_dir/<name>`` atomically; returns timing figures."""
        kind = self.cfg.output.kind
        name = sample_name(kind, index)
        final = out_dir / name
        tmp_root = out_dir / ".tmp"
        tmp_root.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix=f"{name}.", dir=tmp_root))
        t0 = time.perf_counter()
        try:
            stage = work / name
            timings = getattr(self, f"_render_{kind}")(stage, work, seed, index)
            if final.exists():  # another worker finished it first (retried task)
                shutil.rmtree(work, ignore_errors=True)
            else:
                os.rename(stage, final)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        wall = time.perf_counter() - t0
        return {"index": index, "wall_s": wall, "cycles_render_s": sum(t["cycles_render_s"] for t in timings),
                "cycles_total_s": sum(t["cycles_total_s"] for t in timings), "renders": len(timings)}

    def _scene_desc(self, rng_geo, rng_mat):
        from .scenes import build_scene, resample_materials

        c = self.cfg.scene
        desc = build_scene(c.kind, rng_geo, c.objects, self.user_meshes, c.user_mesh_count)
        return resample_materials(desc, rng_mat, c.texture_probability, c.albedo_value, c.albedo_model)

    def _base_meta(self, seed, index, desc):
        return {"seed": int(seed), "index": int(index), "scene": desc.summary(), "config_kind": self.cfg.output.kind}

    def _render_triplet(self, stage: Path, work: Path, seed: int, index: int) -> list:
        from .lighting import sample_lighting
        from .scenes import resample_materials, sample_camera

        g_geo, g_mat1, g_mat3, g_l1, g_l2, g_cam, g_pipe, _ = sample_rngs(seed, index)
        c = self.cfg
        desc1 = self._scene_desc(g_geo, g_mat1)
        desc3 = resample_materials(desc1, g_mat3, c.scene.texture_probability, c.scene.albedo_value,
                                   c.scene.albedo_model)
        cam = sample_camera(desc1, g_cam, c.camera)
        light1 = sample_lighting(c, g_l1)
        light2 = sample_lighting(c, g_l2, avoid_sun=light1.sun_world)
        scene = self._new_scene(c.image.width, c.image.height, True, c.image.denoise)
        objs = self.bs.build_objects(scene, desc1)
        self.bs.add_camera(scene, cam.R_world_from_camera, cam.location, cam.hfov_deg)
        base = self._base_meta(seed, index, desc1)
        timings = []
        for view, light, desc in (("ref", light1, desc1), ("same_albedo", light2, desc1), ("same_shading", light1, desc3)):
            light = self._apply_lighting(scene, light, work)
            if view == "same_shading":
                self.bs.assign_materials(objs, desc3)
            passes = self._render(scene, work, view)
            timings.append(passes["__timing__"])
            meta = {**base, "view": view, "albedo_id": "A3" if view == "same_shading" else "A1",
                    "shading_id": "S2" if view == "same_albedo" else "S1"}
            self._write_view(stage / view, passes, cam, light, meta, g_pipe)
        _write_json(stage / "triplet.json", {"views": list(TRIPLET_VIEWS), "seed": int(seed), "index": int(index)})
        return timings

    def _render_sequence(self, stage: Path, work: Path, seed: int, index: int) -> list:
        from .lighting import sample_lighting
        from .scenes import aim_at_sun, camera_path, scene_triangles, sun_visible

        g_geo, g_mat1, _, g_l1, _, g_cam, g_pipe, _ = sample_rngs(seed, index)
        c = self.cfg
        desc = self._scene_desc(g_geo, g_mat1)
        path = c.output.path
        if path == "any":
            path = "static" if g_cam.random() < 0.35 else "random"
        path_kind, cams = camera_path(desc, g_cam, c.camera, c.output.frames, path)
        light = sample_lighting(c, g_l1)
        aimed = c.camera.sun_in_view_probability > 0 and g_cam.random() < c.camera.sun_in_view_probability
        if aimed:
            cams, aimed = aim_at_sun(desc, cams, path_kind, light.elevation_deg, light.azimuth_deg, g_cam,
                                     c.camera.clearance_m)
        # in view: inside a frame and not hidden by the scene (a roof, a tree, a hill), on any frame
        visible = sun_visible(cams, light.sun_world, c.image.width / c.image.height, scene_triangles(desc))
        sun_in_view = any(visible)
        # only the camera moves between frames: Cycles keeps the synced scene (same pixels, no per-frame sync)
        scene = self._new_scene(c.image.width, c.image.height, True, c.image.denoise, persistent=True)
        self.bs.build_objects(scene, desc)
        cam_obj = self.bs.add_camera(scene, cams[0].R_world_from_camera, cams[0].location, cams[0].hfov_deg)
        light = self._apply_lighting(scene, light, work)
        base = {**self._base_meta(seed, index, desc), "path": path_kind, "sun_in_view": bool(sun_in_view),
                "sun_aimed": bool(aimed)}
        frames, timings = [], []
        shot = None
        if c.pipeline.per_sequence:
            from estimator.core.camera_pipeline import sample_params

            shot = sample_params(c.pipeline, g_cam)
        for k, cam in enumerate(cams):
            self.bs.set_camera_pose(cam_obj, cam.R_world_from_camera, cam.location)
            passes = self._render(scene, work, f"f{k}")
            timings.append(passes["__timing__"])
            fname = f"frame_{k:02d}"
            self._write_view(stage / fname, passes, cam, light, {**base, "frame": k}, g_pipe, pipeline_params=shot)
            frames.append({"image": f"{fname}/image.png", "R_world_from_camera": cam.R_world_from_camera.tolist(),
                           "sun_visible": visible[k]})
        _write_json(stage / "poses.json", {"hfov_deg": cams[0].hfov_deg, "frames": frames,
                                           "sun_world": [float(x) for x in light.sun_world], "path": path_kind,
                                           "sun_in_view": bool(sun_in_view), "sun_aimed": bool(aimed)})
        return timings

    def _render_panorama(self, stage: Path, work: Path, seed: int, index: int) -> list:
        from estimator.core.geometry import camera_pose

        from .lighting import sample_lighting
        from .scenes import CameraSpec, sample_camera

        g_geo, g_mat1, _, g_l1, _, g_cam, g_pipe, _ = sample_rngs(seed, index)
        c = self.cfg
        desc = self._scene_desc(g_geo, g_mat1)
        spot = sample_camera(desc, g_cam, c.camera)
        light = sample_lighting(c, g_l1)
        W = c.output.panorama_width
        scene = self._new_scene(W, W // 2, False, c.image.denoise)
        self.bs.build_objects(scene, desc)
        self.bs.add_panorama_camera(scene, spot.location)
        light = self._apply_lighting(scene, light, work)
        passes = self._render(scene, work, "pano")
        cam = CameraSpec(spot.location, 90.0, 0.0, 0.0, 360.0)
        assert np.allclose(cam.R_world_from_camera, camera_pose(90.0))
        self._write_view(stage, passes, cam, light, self._base_meta(seed, index, desc), g_pipe, panorama=True)
        return [passes["__timing__"]]


# ------------------------------------------------------------------------------------------ orchestration

_WORKER: Renderer | None = None
_WORKER_ERROR: str | None = None
_STOP = threading.Event()


def _on_sigint(signum, frame) -> None:
    """Ctrl-C while rendering: Blender swallows a KeyboardInterrupt raised inside Cycles and renders on, so the
    first Ctrl-C only asks to stop after the current render (a few seconds; the sample in flight stays in
    .tmp/ and --resume redoes it), and a second one ends the process at once."""
    if _STOP.is_set():
        os._exit(130)
    _STOP.set()
    print("\ninterrupting after the current render (Ctrl-C again to stop at once)", file=sys.stderr, flush=True)


def _clean_sys_path() -> None:
    """A spawned worker inherits the parent's sys.path, which holds Blender's own scripts/modules once bpy is
    imported there; its `bpy` package would shadow the pip module's, so drop those entries first."""
    if "bpy" not in sys.modules:
        sys.path[:] = [p for p in sys.path if f"{os.sep}bpy{os.sep}" not in p]


def _worker_init(cfg_dict: dict, threads: int, device: str = "cpu") -> None:
    """Start a worker's warm Blender. Never raises: a failing initializer makes multiprocessing respawn
    workers forever, so the error is kept and reported per sample instead."""
    global _WORKER, _WORKER_ERROR
    _clean_sys_path()
    if multiprocessing.parent_process() is not None:  # a pool worker: the parent handles Ctrl-C and ends the pool
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        from .config import RenderConfig as _RC

        _WORKER = Renderer(_cfg.from_dict(_RC, cfg_dict), threads, device)
    except Exception as exc:
        _WORKER_ERROR = f"worker could not start Blender: {type(exc).__name__}: {exc}"


def _worker_render(job):
    out_dir, seed, index = job
    if _WORKER is None:
        return {"index": index, "error": _WORKER_ERROR or "worker not started"}
    try:
        return _WORKER.render_sample(Path(out_dir), seed, index)
    except Exception as exc:  # report, keep the pool alive
        return {"index": index, "error": f"{type(exc).__name__}: {exc}"}


@dataclass
class RenderReport:
    rendered: list
    skipped: int
    failed: list
    wall_s: float
    ray: dict | None = None  # --ray: per-shard reports, deliveries per sample, task starts


def prepare_dataset(cfg: RenderConfig, out_dir: Path, count: int, seed: int, resume: bool, preset: str | None,
                    recipe: str | None = None) -> None:
    """Create ``out_dir`` with ``dataset.yaml``, or check that an existing one matches (with --resume).
    ``recipe``: the configuration file it was made from, recorded so that an evaluation report can name its
    footage by recipe, seed and count. A ``dataset.yaml`` without a single sample beside it (a run that failed or
    was killed before its first sample) holds nothing to protect: without --resume it is replaced, so that the
    corrected command runs."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"--seed: must be an integer >= 0, got {seed!r}")
    out_dir.mkdir(parents=True, exist_ok=True)
    meta_path = out_dir / "dataset.yaml"
    if not resume and meta_path.exists() and not any(p.name.startswith(SAMPLE_PREFIX[k]) for k in SAMPLE_PREFIX
                                                     for p in out_dir.iterdir()):
        meta_path.unlink()
    record = {"sunlit_version": code_version(), "seed": int(seed), "count": int(count), "preset": preset,
              "kind": cfg.output.kind, "config": _cfg.to_dict(cfg)}
    if recipe:
        record["recipe"] = str(recipe)
    if meta_path.exists():
        old = _cfg.read_yaml(meta_path)
        try:  # settings added since the dataset was started compare at their defaults
            old_config = _cfg.to_dict(_cfg.from_dict(RenderConfig, old.get("config") or {}))
        except (TypeError, ValueError, InputError):
            old_config = None
        if old_config != record["config"] or old.get("seed") != seed:
            raise InputError(f"{out_dir}: holds a dataset with another configuration or seed; use a new --out")
        if not resume and any(p.name.startswith(SAMPLE_PREFIX[cfg.output.kind]) for p in out_dir.iterdir()):
            raise InputError(f"{out_dir}: already holds samples; pass --resume to continue it")
        if old.get("count", 0) >= count:
            return
    elif any(p for p in out_dir.iterdir() if not p.name.startswith(".")):
        raise InputError(f"{out_dir}: is not empty and holds no dataset.yaml; choose an empty folder")
    tmp = meta_path.with_suffix(".yaml.tmp")
    tmp.write_text(_cfg.dump_yaml(record))
    os.replace(tmp, meta_path)


def render_dataset(cfg: RenderConfig, out_dir: str | Path, count: int, seed: int = 0, shard: tuple[int, int] = (0, 1),
                   resume: bool = False, workers: int = 1, preset: str | None = None, progress: bool = True,
                   threads: int | None = None, device: str = "cpu", recipe: str | None = None) -> RenderReport:
    from tqdm import tqdm

    if count < 1:
        raise InputError("--count: must be >= 1")
    if workers < 1:
        raise InputError("--workers: must be >= 1")
    out_dir = Path(out_dir)
    prepare_dataset(cfg, out_dir, count, seed, resume, preset, recipe)
    k, n = shard
    kind = cfg.output.kind
    todo = [i for i in range(k, count, n) if not (out_dir / sample_name(kind, i)).exists()]
    skipped = len(range(k, count, n)) - len(todo)
    tmp_root = out_dir / ".tmp"
    if tmp_root.exists() and shard == (0, 1):
        shutil.rmtree(tmp_root, ignore_errors=True)  # leftovers of a killed run
    if threads is None:
        threads = max(1, (os.cpu_count() or 1) // workers)
    rendered, failed = [], []
    t0 = time.perf_counter()
    bar = tqdm(total=len(todo), unit="sample", desc=f"render {kind}", disable=not progress, dynamic_ncols=True)
    jobs = [(str(out_dir), seed, i) for i in todo]
    _STOP.clear()
    in_main = threading.current_thread() is threading.main_thread()
    old_handler = signal.signal(signal.SIGINT, _on_sigint) if in_main and workers == 1 else None
    try:
        if workers == 1 or len(todo) <= 1:
            _worker_init(_cfg.to_dict(cfg), threads, device)
            for job in jobs:
                if _STOP.is_set():
                    raise KeyboardInterrupt
                r = _worker_render(job)
                (failed if "error" in r else rendered).append(r)
                bar.update(1)
        else:
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            with ctx.Pool(workers, initializer=_worker_init, initargs=(_cfg.to_dict(cfg), threads, device)) as pool:
                for r in pool.imap_unordered(_worker_render, jobs):
                    (failed if "error" in r else rendered).append(r)
                    bar.update(1)
    finally:
        bar.close()
        if old_handler is not None:
            signal.signal(signal.SIGINT, old_handler)
    if tmp_root.exists() and not any(tmp_root.iterdir()):
        tmp_root.rmdir()
    for f in failed:
        print(f"sample {f['index']}: failed: {f['error']}", file=sys.stderr)
    return RenderReport(rendered, skipped, failed, time.perf_counter() - t0)
