"""Blender side of datagen: builds scenes, skies, lamps and cameras in ``bpy`` and renders passes.

This is one of the two places that touch ``bpy`` (the other is ``blender_addon``). Everything it builds comes
from plain descriptions made in :mod:`datagen.scenes` and :mod:`datagen.sampling`.

Facts used here (shared/notes/bpy-5.0.md): Blender's PREETHAM sky equals the project's Appendix A sky times
:data:`BLENDER_PREETHAM_SCALE`; a Sun lamp shines down its local -Z, so its +Z is the sun direction; a
panorama camera with ``rotation_euler = (90, 0, 0)`` looks along +Y.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ._bpy import import_bpy

bpy = import_bpy()
from mathutils import Matrix, Vector  # noqa: E402  (mathutils ships with bpy)

# Blender's PREETHAM radiance / estimator.sky.preetham_radiance (kcd/m^2); measured: 0.0600 +- 0.0001.
BLENDER_PREETHAM_SCALE = 0.06

PASSES = ("Combined", "DiffCol", "DiffDir", "DiffInd", "Normal", "Depth")


def reset_scene() -> "bpy.types.Scene":
    """Start from an empty factory scene and drop orphan data so memory does not grow across samples."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    for coll in (bpy.data.meshes, bpy.data.materials, bpy.data.images, bpy.data.worlds, bpy.data.lights,
                 bpy.data.cameras, bpy.data.node_groups):
        for block in list(coll):
            if block.users == 0:
                coll.remove(block)
    return bpy.context.scene


def setup_render(scene, width: int, height: int, samples: int, passes: bool = True, denoise: bool = False,
                 threads: int = 0, light_bounces: int = 3) -> None:
    """Cycles on the CPU with the diffuse passes that datagen writes (see PASSES)."""
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = int(samples)
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = bool(denoise)
    scene.cycles.max_bounces = light_bounces
    scene.cycles.diffuse_bounces = light_bounces
    scene.cycles.glossy_bounces = 0
    scene.cycles.transmission_bounces = 0
    scene.cycles.volume_bounces = 0
    scene.cycles.transparent_max_bounces = 2
    scene.cycles.seed = 0
    scene.render.resolution_x = int(width)
    scene.render.resolution_y = int(height)
    scene.render.resolution_percentage = 100
    scene.render.film_transparent = False
    scene.view_settings.view_transform = "Standard"
    if threads:
        scene.render.threads_mode = "FIXED"
        scene.render.threads = int(threads)
    vl = scene.view_layers[0]
    vl.use_pass_combined = True
    vl.use_pass_z = passes
    vl.use_pass_normal = passes
    vl.use_pass_diffuse_color = passes
    vl.use_pass_diffuse_direct = passes
    vl.use_pass_diffuse_indirect = passes
    settings = scene.render.image_settings
    settings.media_type = "MULTI_LAYER_IMAGE"
    settings.file_format = "OPEN_EXR_MULTILAYER"
    settings.color_depth = "32"
    settings.exr_codec = "ZIP"


def render(scene, path: str | Path) -> Path:
    """Render the scene's camera to a multilayer EXR at ``path``."""
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    return Path(path)


def _world(scene):
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.use_nodes = True
    nt = world.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputWorld")
    bg = nt.nodes.new("ShaderNodeBackground")
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])
    return nt, bg


def set_sky_blender(scene, sun_world, turbidity: float, sky_type: str = "PREETHAM", strength: float = 1.0,
                    ground_albedo: float = 0.3) -> None:
    """Blender's own analytic sky (PREETHAM or HOSEK_WILKIE) for a world sun direction."""
    nt, bg = _world(scene)
    sky = nt.nodes.new("ShaderNodeTexSky")
    sky.sky_type = sky_type
    sky.sun_direction = tuple(float(x) for x in sun_world)
    sky.turbidity = float(turbidity)
    sky.ground_albedo = float(ground_albedo)
    bg.inputs["Strength"].default_value = float(strength)
    nt.links.new(sky.outputs["Color"], bg.inputs["Color"])


def set_sky_image(scene, exr_path: str | Path, strength: float = 1.0):
    """An equirectangular sky image (e.g. ``sunlit sky`` output) as an Environment Texture, default mapping."""
    nt, bg = _world(scene)
    env = nt.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(str(exr_path), check_existing=False)
    env.interpolation = "Linear"
    bg.inputs["Strength"].default_value = float(strength)
    nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    return env.image


def add_sun_lamp(scene, sun_world, strength: float = 4.0, angle_deg: float = 0.53, name: str = "Sun"):
    """A Sun lamp whose local +Z is ``sun_world`` (it shines down -Z, away from the sun)."""
    light = bpy.data.lights.new(name, type="SUN")
    light.energy = float(strength)
    light.angle = math.radians(angle_deg)
    obj = bpy.data.objects.new(name, light)
    scene.collection.objects.link(obj)
    point_lamp(obj, sun_world)
    return obj


def point_lamp(obj, sun_world) -> None:
    obj.rotation_mode = "QUATERNION"
    obj.rotation_quaternion = Vector(tuple(float(x) for x in sun_world)).normalized().to_track_quat("Z", "Y")


def lamp_sun_direction(obj) -> np.ndarray:
    """The world sun direction a lamp stands for: its local +Z axis."""
    bpy.context.view_layer.update()  # matrix_world is refreshed only by a depsgraph update
    m = obj.matrix_world.to_3x3()
    return np.array([m[0][2], m[1][2], m[2][2]])


def add_camera(scene, R_world_from_camera, location, hfov_deg: float, name: str = "Camera"):
    """A perspective camera with the given pose (rotation part of ``matrix_world``) and horizontal FOV."""
    cam = bpy.data.cameras.new(name)
    cam.sensor_fit = "HORIZONTAL"
    cam.sensor_width = 36.0
    cam.angle = math.radians(hfov_deg)
    cam.clip_start = 0.05
    cam.clip_end = 2000.0
    obj = bpy.data.objects.new(name, cam)
    scene.collection.objects.link(obj)
    set_camera_pose(obj, R_world_from_camera, location)
    scene.camera = obj
    return obj


def set_camera_pose(obj, R_world_from_camera, location) -> None:
    R = np.asarray(R_world_from_camera, dtype=np.float64)
    m = Matrix(((R[0, 0], R[0, 1], R[0, 2], location[0]), (R[1, 0], R[1, 1], R[1, 2], location[1]),
                (R[2, 0], R[2, 1], R[2, 2], location[2]), (0, 0, 0, 1)))
    obj.matrix_world = m


def add_panorama_camera(scene, location=(0.0, 0.0, 1.7), name: str = "Panorama"):
    """Equirectangular camera looking east (+X), so that its renders have exactly the layout of a World
    Environment Texture with default mapping (:func:`estimator.sky.equirect_directions`)."""
    cam = bpy.data.cameras.new(name)
    cam.type = "PANO"
    cam.panorama_type = "EQUIRECTANGULAR"
    cam.clip_start = 0.05
    cam.clip_end = 2000.0
    obj = bpy.data.objects.new(name, cam)
    scene.collection.objects.link(obj)
    obj.rotation_euler = (math.pi / 2, 0.0, -math.pi / 2)
    obj.location = location
    scene.camera = obj
    return obj
