"""Static plates with a known sun and a vertical pole casting its shadow: the test footage of the shadow tool
(``sunlit estimate --shadow``, the add-on's *Sun from Shadow*) and the picture of its how-to.

:func:`sample_plate` is pure: it draws a sun, a camera pose and a pole so that the pole's foot, its top and
its shadow's tip are all in frame, and gives those three points' exact pixels (origin top-left, y down).
:func:`render_plate` renders it with Blender (Cycles, Blender's Preetham sky, a Sun lamp) into a folder with
``image.png``, ``poses.json`` (docs/formats.md) and ``truth.json`` (the sun and the exact clicks).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from estimator.core.errors import InputError
from estimator.core.geometry import camera_pose, sun_vector
from estimator.core.shadow import project_point


@dataclass(frozen=True)
class Plate:
    sun_elevation_deg: float
    sun_azimuth_deg: float
    camera_yaw_deg: float
    camera_pitch_deg: float
    camera_roll_deg: float
    camera_height_m: float
    pole_base: tuple[float, float, float]  # world metres; the camera stands at (0, 0, camera_height_m)
    pole_height_m: float
    size: tuple[int, int]
    hfov_deg: float
    base_px: tuple[float, float]
    top_px: tuple[float, float]
    tip_px: tuple[float, float]

    @property
    def sun_world(self) -> np.ndarray:
        return sun_vector(self.sun_elevation_deg, self.sun_azimuth_deg)

    @property
    def R_world_from_camera(self) -> np.ndarray:
        return camera_pose(self.camera_yaw_deg, self.camera_pitch_deg, self.camera_roll_deg)

    def shadow_arg(self, frame: str = "image.png") -> str:
        """The exact clicks as ``--shadow`` takes them."""
        return f"{frame}:" + ":".join(f"{p[0]:.3f},{p[1]:.3f}" for p in (self.base_px, self.top_px, self.tip_px))


def sample_plate(rng: np.random.Generator, size=(320, 240), hfov_deg: float = 60.0,
                 elevation_range=(12.0, 65.0), margin_px: float = 12.0) -> Plate:
    """A plate whose pole (foot, top) and shadow tip lie inside the frame, ``margin_px`` from its edges."""
    w, h = size
    for _ in range(1000):
        el = float(rng.uniform(*elevation_range))
        az = float(rng.uniform(0, 360))
        cam_h = float(rng.uniform(1.4, 1.8))
        yaw = float(rng.uniform(0, 360))
        pitch = float(rng.uniform(-18, -6))
        roll = float(rng.uniform(-3, 3))
        dist = float(rng.uniform(4.0, 9.0))
        side = float(rng.uniform(-0.25, 0.25))  # radians off the view axis
        heading = np.radians(yaw) + side
        base = np.array([dist * np.sin(heading), dist * np.cos(heading), 0.0])
        pole_h = float(rng.uniform(1.6, 2.4))
        s = sun_vector(el, az)
        horiz = s[:2] / np.linalg.norm(s[:2])
        tip = base - np.r_[horiz * pole_h / np.tan(np.radians(el)), 0.0]
        cam = np.array([0.0, 0.0, cam_h])
        R = camera_pose(yaw, pitch, roll)
        try:
            px = [project_point(R, p - cam, size, hfov_deg) for p in (base, base + [0, 0, pole_h], tip)]
        except InputError:  # a point behind the camera
            continue
        inside = all(margin_px <= p[0] <= w - margin_px and margin_px <= p[1] <= h - margin_px for p in px)
        if inside and np.linalg.norm(px[0] - px[2]) > 15:
            return Plate(el, az, yaw, pitch, roll, cam_h, tuple(base), pole_h, tuple(size), hfov_deg,
                         *(tuple(float(x) for x in p) for p in px))
    raise RuntimeError("sample_plate: no plate with the pole and its shadow in frame")


def render_plate(plate: Plate, out: str | Path, samples: int = 16, seed: int = 0, sun_world=None,
                 virtual_box: bool = False) -> Path:
    """Render ``plate`` into the folder ``out`` (created): image.png, poses.json, truth.json. ``sun_world``
    lights it with another sun (an estimate) and ``virtual_box`` adds a 0.8 m box beside the pole, as an artist
    adds a virtual object, to see whether its shadow matches."""
    import bpy

    from estimator.core.camera_pipeline import linear_to_srgb_u8
    from estimator.core.world import sun_lamp

    from . import blender_scene as bs
    from .scenes import Material

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    scene = bs.reset_scene()
    w, h = plate.size
    bs.setup_render(scene, w, h, samples, passes=False)
    s = plate.sun_world if sun_world is None else np.asarray(sun_world, dtype=np.float64)
    bs.set_sky_blender(scene, s, 3.0, "PREETHAM")
    bs.add_sun_lamp(scene, s, strength=sun_lamp(s, 3.0).strength)
    bs.add_camera(scene, plate.R_world_from_camera, (0.0, 0.0, plate.camera_height_m), plate.hfov_deg)
    bpy.ops.mesh.primitive_plane_add(size=200.0, location=(0.0, 0.0, 0.0))
    ground = bpy.context.active_object
    ground.data.materials.append(bs.make_material(
        Material("noise", ((0.16, 0.15, 0.13), (0.28, 0.26, 0.22)), 0.6, tuple(rng.uniform(-9, 9, 3))), "ground"))
    bx, by, _ = plate.pole_base
    bpy.ops.mesh.primitive_cylinder_add(radius=0.07, depth=plate.pole_height_m,
                                        location=(bx, by, plate.pole_height_m / 2))
    pole = bpy.context.active_object
    pole.data.materials.append(bs.make_material(Material("flat", ((0.5, 0.5, 0.52),)), "pole"))
    if virtual_box:
        side = np.cross([0.0, 0.0, 1.0], np.r_[bx, by, 0.0])
        horiz = plate.sun_world[:2] / np.linalg.norm(plate.sun_world[:2])
        side *= 1.4 * -np.sign(np.dot(side[:2], -horiz) or 1.0) / np.linalg.norm(side)  # away from the shadow
        bpy.ops.mesh.primitive_cube_add(size=0.8, location=(bx + side[0], by + side[1], 0.4))
        box = bpy.context.active_object
        box.data.materials.append(bs.make_material(Material("flat", ((0.6, 0.12, 0.08),)), "virtual"))
    exr = out / "render.exr"
    bs.render(scene, exr)
    lin = bs.read_passes(exr)["Combined"][..., :3]
    exr.unlink()
    exposure = 0.18 / max(float(np.median(lin.mean(axis=2))), 1e-6)
    from PIL import Image

    Image.fromarray(linear_to_srgb_u8(lin, exposure)).save(out / "image.png")
    (out / "poses.json").write_text(json.dumps({"hfov_deg": plate.hfov_deg, "frames": [
        {"image": "image.png", "R_world_from_camera": plate.R_world_from_camera.tolist()}]}, indent=1))
    (out / "truth.json").write_text(json.dumps({**asdict(plate), "sun_world": plate.sun_world.tolist(),
                                                "shadow": plate.shadow_arg()}, indent=1))
    return out
