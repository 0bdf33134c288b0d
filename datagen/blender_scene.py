"""Blender side of datagen: builds scenes, skies, lamps and cameras in ``bpy`` and renders passes.

This is one of the two places that touch ``bpy`` (the other is ``blender_addon``). Everything it builds comes
from plain descriptions made in :mod:`datagen.scenes` and :mod:`datagen.sampling`.

Facts used here (shared/notes/bpy-5.0.md): Blender's PREETHAM sky equals the project's Appendix A sky times
:data:`BLENDER_PREETHAM_SCALE`; a Sun lamp shines down its local -Z, so its +Z is the sun direction; a
panorama camera with ``rotation_euler = (90, 0, 0)`` looks along +Y.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
from pathlib import Path

import numpy as np

from ._bpy import import_bpy

bpy = import_bpy()
from mathutils import Matrix, Vector  # noqa: E402  (mathutils ships with bpy)

from .lighting import BLENDER_PREETHAM_SCALE  # noqa: E402,F401  (re-exported for Blender-side callers)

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


GPU_BACKENDS = ("OPTIX", "CUDA", "HIP", "ONEAPI", "METAL")


def select_device(kind: str = "cpu") -> tuple[str, str, str | None]:
    """Cycles' device for ``kind`` (cpu, gpu = the first of OptiX, CUDA, HIP, oneAPI, Metal that has a
    device, or one of those by name): (scene.cycles.device, what was chosen in words, a warning or None).
    Without such a device it falls back to the CPU with a warning."""
    kind = kind.lower()
    if kind == "cpu":
        return "CPU", "cpu", None
    backends = GPU_BACKENDS if kind == "gpu" else (kind.upper(),)
    try:
        prefs = bpy.context.preferences.addons["cycles"].preferences
    except (KeyError, AttributeError):
        return "CPU", "cpu", f"--device {kind}: this Blender has no Cycles GPU preferences; rendering on the CPU"
    for backend in backends:
        try:
            prefs.compute_device_type = backend
        except TypeError:  # not built into this Blender
            continue
        prefs.get_devices()
        gpus = [d for d in prefs.devices if d.type == backend]
        if gpus:
            for d in prefs.devices:
                d.use = d.type == backend
            return "GPU", f"{backend.lower()}: " + ", ".join(d.name for d in gpus), None
    return "CPU", "cpu", f"--device {kind}: no {'/'.join(b for b in backends)} device found; rendering on the CPU"


def setup_render(scene, width: int, height: int, samples: int, passes: bool = True, denoise: bool = False,
                 threads: int = 0, light_bounces: int = 3, filter_width_px: float = 1.5, device: str = "CPU",
                 denoise_quality: str = "high", persistent: bool = False) -> None:
    """Cycles on ``device`` (CPU or GPU, see select_device) with the diffuse passes that datagen writes (see
    PASSES). The scene, its seed and the labels do not depend on the device; pixels differ within noise.
    ``persistent`` keeps Cycles' synced scene between renders of this scene (the frames of a sequence, where
    only the camera moves): the same pixels bit for bit, without re-syncing the world and geometry on every
    frame (measured: 6-13 s of a 17-38 s validation frame)."""
    scene.render.engine = "CYCLES"
    scene.cycles.device = device
    scene.cycles.samples = int(samples)
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = bool(denoise)
    scene.cycles.denoising_prefilter = "ACCURATE" if denoise_quality == "high" else "FAST"
    scene.cycles.denoising_quality = denoise_quality.upper()
    scene.cycles.max_bounces = light_bounces
    scene.cycles.diffuse_bounces = light_bounces
    scene.cycles.glossy_bounces = 0
    scene.cycles.transmission_bounces = 0
    scene.cycles.volume_bounces = 0
    scene.cycles.transparent_max_bounces = 2
    scene.cycles.seed = 0
    scene.render.use_persistent_data = bool(persistent)
    # A pixel filter averages different surface points into one pixel, where the mean of albedo * shading
    # is not the product of the means; the smallest width (0.01 px) keeps image = albedo * shading exact.
    scene.cycles.filter_width = float(filter_width_px)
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


@contextlib.contextmanager
def _quiet_stdout():
    """Blender's C code prints a line per render to fd 1; keep it off the progress bar."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def render(scene, path: str | Path, quiet: bool = True) -> Path:
    """Render the scene's camera to a multilayer EXR at ``path``."""
    scene.render.filepath = str(path)
    with _quiet_stdout() if quiet else contextlib.nullcontext():
        bpy.ops.render.render(write_still=True)
    if not Path(path).is_file():
        raise RuntimeError(f"Blender did not write {path}")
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


SCATTERING_SKIES = ("MULTIPLE_SCATTERING", "SINGLE_SCATTERING")


def bake_scattering_sky(sky_type: str, sun_world, width: int = 512, aerosol_density: float = 1.0,
                        air_density: float = 1.0, ozone_density: float = 1.0, samples: int = 4) -> np.ndarray:
    """Blender's physically based sky (MULTIPLE_SCATTERING or SINGLE_SCATTERING) without its sun disc,
    rendered once to an equirectangular (W/2, W, 3) float32 image in the layout of
    :func:`estimator.core.sky.equirect_directions`. The scattering skies cost about 1.5 s of scene sync per render
    (shared notes); a baked image costs nothing per later render and lets us measure the sky's irradiance.
    The lamp lights the scene and the camera sees the sun as the Lalonde-Matthews lobe, as for other skies."""
    import tempfile

    from estimator.core.geometry import elevation_azimuth

    if sky_type not in SCATTERING_SKIES:
        raise ValueError(f"bake_scattering_sky: {sky_type} is not a scattering sky")
    main = bpy.context.window.scene
    bake = bpy.data.scenes.new("sunlit_sky_bake")
    try:
        setup_render(bake, width, width // 2, samples, passes=False, denoise=False, filter_width_px=0.01)
        world = bpy.data.worlds.new("sunlit_sky_bake")
        bake.world = world
        world.use_nodes = True
        world.cycles.sampling_method = "NONE"  # nothing in the bake scene is lit; the camera sees the sky itself
        nt = world.node_tree
        bg = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeBackground")
        sky = nt.nodes.new("ShaderNodeTexSky")
        sky.sky_type = sky_type
        sky.sun_disc = False
        el, az = elevation_azimuth(sun_world)
        sky.sun_elevation = math.radians(float(el))
        sky.sun_rotation = math.radians(float(az))  # atan2(dx, dy): the shared notes' measured convention
        sky.aerosol_density = float(aerosol_density)
        sky.air_density = float(air_density)
        sky.ozone_density = float(ozone_density)
        nt.links.new(sky.outputs["Color"], bg.inputs["Color"])
        add_panorama_camera(bake, (0.0, 0.0, 0.0), name="sunlit_sky_bake")
        bpy.context.window.scene = bake
        with tempfile.TemporaryDirectory() as tmp:
            passes = read_passes(render(bake, Path(tmp) / "sky.exr"))
        return passes["Combined"][..., :3].astype(np.float32)
    finally:
        bpy.context.window.scene = main
        cam = bake.camera
        bpy.data.scenes.remove(bake)
        if cam is not None:
            data = cam.data
            bpy.data.objects.remove(cam)
            bpy.data.cameras.remove(data)


def set_world_sampling(world, map_resolution: int = 0) -> None:
    """How Cycles importance-samples the world light: Blender's automatic map (0), or a square map of
    ``map_resolution`` pixels a side. Automatic spends 11-13 s of scene sync on an image or scattering sky with
    a cloud deck at 384 px and 8 samples here; a 256 map costs 0.2 s and the frames stay within 49.5 dB PSNR
    (docs/eval/render-cuts.txt), far less change than halving the samples makes."""
    if map_resolution:
        world.cycles.sampling_method = "MANUAL"
        world.cycles.sample_map_resolution = int(map_resolution)
    else:
        world.cycles.sampling_method = "AUTOMATIC"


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
    Environment Texture with default mapping (:func:`estimator.core.sky.equirect_directions`)."""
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


# ---------------------------------------------------------------------------------------------- scenes


def _socket(sockets, identifier):
    for s in sockets:
        if s.identifier == identifier:
            return s
    raise KeyError(identifier)


def make_material(spec, name: str):
    """A pure-diffuse (Lambertian) material from a :class:`datagen.scenes.Material`, patterns in object
    coordinates scaled in metres. Pure diffuse keeps ``Combined = DiffCol * (DiffDir + DiffInd)``."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    bsdf = nt.nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Roughness"].default_value = 0.0
    nt.links.new(bsdf.outputs["BSDF"], out.inputs["Surface"])
    c = [tuple(col) + (1.0,) for col in spec.colors]
    if spec.kind == "flat":
        bsdf.inputs["Color"].default_value = c[0]
        return mat
    coord = nt.nodes.new("ShaderNodeTexCoord")
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.inputs["Location"].default_value = spec.offset
    s = 1.0 / max(spec.scale, 1e-3)
    mapping.inputs["Scale"].default_value = (s, s, s)
    vec = coord.outputs["Object"]
    if spec.kind == "windows":  # (along-facade, height) for axis-aligned boxes: x + y, z
        sep = nt.nodes.new("ShaderNodeSeparateXYZ")
        add = nt.nodes.new("ShaderNodeMath")
        comb = nt.nodes.new("ShaderNodeCombineXYZ")
        nt.links.new(vec, sep.inputs[0])
        nt.links.new(sep.outputs["X"], add.inputs[0])
        nt.links.new(sep.outputs["Y"], add.inputs[1])
        nt.links.new(add.outputs[0], comb.inputs["X"])
        nt.links.new(sep.outputs["Z"], comb.inputs["Y"])
        vec = comb.outputs[0]
        mapping.inputs["Scale"].default_value = (1.0, 1.0, 1.0)
    nt.links.new(vec, mapping.inputs["Vector"])
    vec = mapping.outputs["Vector"]

    def mix(fac_socket):
        m = nt.nodes.new("ShaderNodeMix")
        m.data_type = "RGBA"
        nt.links.new(fac_socket, _socket(m.inputs, "Factor_Float"))
        _socket(m.inputs, "A_Color").default_value = c[0]
        _socket(m.inputs, "B_Color").default_value = c[1]
        nt.links.new(_socket(m.outputs, "Result_Color"), bsdf.inputs["Color"])

    if spec.kind == "noise":
        tex = nt.nodes.new("ShaderNodeTexNoise")
        tex.inputs["Scale"].default_value = 2.0
        tex.inputs["Detail"].default_value = 3.0
        nt.links.new(vec, tex.inputs["Vector"])
        ramp = nt.nodes.new("ShaderNodeMapRange")
        ramp.inputs["From Min"].default_value = 0.35
        ramp.inputs["From Max"].default_value = 0.65
        nt.links.new(tex.outputs["Fac"], ramp.inputs["Value"])
        mix(ramp.outputs["Result"])
    elif spec.kind == "voronoi":
        tex = nt.nodes.new("ShaderNodeTexVoronoi")
        tex.inputs["Scale"].default_value = 3.0
        nt.links.new(vec, tex.inputs["Vector"])
        mix(tex.outputs["Distance"])
    elif spec.kind == "wave":
        tex = nt.nodes.new("ShaderNodeTexWave")
        tex.inputs["Scale"].default_value = 2.0
        tex.inputs["Distortion"].default_value = 4.0
        nt.links.new(vec, tex.inputs["Vector"])
        mix(tex.outputs["Fac"])
    elif spec.kind == "checker":
        tex = nt.nodes.new("ShaderNodeTexChecker")
        tex.inputs["Color1"].default_value = c[0]
        tex.inputs["Color2"].default_value = c[1]
        tex.inputs["Scale"].default_value = 1.0
        nt.links.new(vec, tex.inputs["Vector"])
        nt.links.new(tex.outputs["Color"], bsdf.inputs["Color"])
    elif spec.kind in ("brick", "windows"):
        tex = nt.nodes.new("ShaderNodeTexBrick")
        nt.links.new(vec, tex.inputs["Vector"])
        if spec.kind == "windows":  # windows are the bricks, the wall is the mortar
            tex.offset = 0.0
            tex.inputs["Color1"].default_value = c[1]
            tex.inputs["Color2"].default_value = tuple(0.8 * x for x in c[1][:3]) + (1.0,)
            tex.inputs["Mortar"].default_value = c[0]
            tex.inputs["Scale"].default_value = 1.0
            tex.inputs["Brick Width"].default_value = 1.2 * spec.scale + 1.2
            tex.inputs["Row Height"].default_value = 3.0 + 0.3 * spec.scale
            tex.inputs["Mortar Size"].default_value = 0.8
        else:
            tex.inputs["Color1"].default_value = c[0]
            tex.inputs["Color2"].default_value = tuple(0.85 * x for x in c[0][:3]) + (1.0,)
            tex.inputs["Mortar"].default_value = c[1]
            tex.inputs["Scale"].default_value = 3.0
            tex.inputs["Mortar Size"].default_value = 0.02
        nt.links.new(tex.outputs["Color"], bsdf.inputs["Color"])
    else:
        bsdf.inputs["Color"].default_value = c[0]
    return mat


def build_objects(scene, desc) -> list:
    """Create mesh objects for a :class:`datagen.scenes.Scene`; returns them in the description's order."""
    objs = []
    for o in desc.objects:
        mesh = bpy.data.meshes.new(o.name)
        mesh.from_pydata(o.vertices.tolist(), [], o.faces.tolist())
        mesh.validate(clean_customdata=False)
        obj = bpy.data.objects.new(o.name, mesh)
        obj.location = o.location
        obj.rotation_euler = (0.0, 0.0, math.radians(o.rot_z_deg))
        scene.collection.objects.link(obj)
        objs.append(obj)
    assign_materials(objs, desc)
    return objs


def assign_materials(objs, desc) -> None:
    """Give each object a fresh material from the description (old ones are removed)."""
    for obj, o in zip(objs, desc.objects):
        old = list(obj.data.materials)
        obj.data.materials.clear()
        for m in old:
            if m.users == 0:
                bpy.data.materials.remove(m)
        obj.data.materials.append(make_material(o.material, f"{o.name}_mat"))


def _math(nt, op: str, *args):
    """A Math node ``op`` with inputs from sockets or constants; returns its output socket."""
    n = nt.nodes.new("ShaderNodeMath")
    n.operation = op
    for i, v in enumerate(args):
        if isinstance(v, (int, float)):
            n.inputs[i].default_value = float(v)
        else:
            nt.links.new(v, n.inputs[i])
    return n.outputs[0]


def add_clouds(world, coverage: float, scale: float, brightness: float, offset, softness: float = 0.08):
    """A procedural cloud deck over the sky: noise on the plane z = 1 seen along each direction, thresholded
    to ``coverage``, fading towards the horizon; clouds are grey-white of radiance ``brightness``. They light
    the scene like the sky does. Returns the cloud mask socket (0 clear, 1 cloud)."""
    nt = world.node_tree
    out = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputWorld")
    bg = out.inputs["Surface"].links[0].from_node
    sky_socket = bg.inputs["Color"].links[0].from_socket
    coord = nt.nodes.new("ShaderNodeTexCoord")
    sep = nt.nodes.new("ShaderNodeSeparateXYZ")
    nt.links.new(coord.outputs["Generated"], sep.inputs[0])

    def math_node(op, *args):
        return _math(nt, op, *args)

    zc = math_node("MAXIMUM", sep.outputs["Z"], 0.03)
    comb = nt.nodes.new("ShaderNodeCombineXYZ")
    nt.links.new(math_node("DIVIDE", sep.outputs["X"], zc), comb.inputs["X"])
    nt.links.new(math_node("DIVIDE", sep.outputs["Y"], zc), comb.inputs["Y"])
    comb.inputs["Z"].default_value = float(offset[2])
    mapping = nt.nodes.new("ShaderNodeMapping")
    mapping.inputs["Location"].default_value = (float(offset[0]), float(offset[1]), 0.0)
    nt.links.new(comb.outputs[0], mapping.inputs["Vector"])
    noise = nt.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = float(scale)
    noise.inputs["Detail"].default_value = 8.0
    noise.inputs["Roughness"].default_value = 0.6
    nt.links.new(mapping.outputs["Vector"], noise.inputs["Vector"])
    ramp = nt.nodes.new("ShaderNodeMapRange")
    thr = 0.5 + 0.18 * (0.5 - float(coverage)) / 0.5  # noise is ~N(0.5, 0.09): coverage -> threshold
    ramp.inputs["From Min"].default_value = thr - softness
    ramp.inputs["From Max"].default_value = thr + softness
    nt.links.new(noise.outputs["Fac"], ramp.inputs["Value"])
    horizon = nt.nodes.new("ShaderNodeMapRange")
    horizon.inputs["From Min"].default_value = 0.0
    horizon.inputs["From Max"].default_value = 0.25
    nt.links.new(sep.outputs["Z"], horizon.inputs["Value"])
    fac = math_node("MULTIPLY", ramp.outputs["Result"], horizon.outputs["Result"])
    # cloud shading: brighter where the noise is thin (sun-lit edges), darker at dense cores
    shade = math_node("MULTIPLY_ADD", noise.outputs["Fac"], -1.2, 1.5)
    cloud_rgb = nt.nodes.new("ShaderNodeCombineColor")
    for ch in ("Red", "Green", "Blue"):
        nt.links.new(math_node("MULTIPLY", shade, float(brightness)), cloud_rgb.inputs[ch])
    mix = nt.nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    nt.links.new(fac, _socket(mix.inputs, "Factor_Float"))
    nt.links.new(sky_socket, _socket(mix.inputs, "A_Color"))
    nt.links.new(cloud_rgb.outputs["Color"], _socket(mix.inputs, "B_Color"))
    nt.links.new(_socket(mix.outputs, "Result_Color"), bg.inputs["Color"])
    return fac


def add_camera_sun(world, sun_world, w_sun, beta: float, kappa: float, occluder=None) -> None:
    """Let camera rays (only) see the sun as the Lalonde-Matthews lobe ``w_sun exp(-beta exp(-kappa/gamma))``.

    Lighting comes from the Sun lamp, so the lobe is hidden from every other ray and nothing is lit twice.
    """
    nt = world.node_tree
    out = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputWorld")
    sky_shader = out.inputs["Surface"].links[0].from_socket
    coord = nt.nodes.new("ShaderNodeTexCoord")
    norm = nt.nodes.new("ShaderNodeVectorMath")
    norm.operation = "NORMALIZE"
    nt.links.new(coord.outputs["Generated"], norm.inputs[0])
    dot = nt.nodes.new("ShaderNodeVectorMath")
    dot.operation = "DOT_PRODUCT"
    dot.inputs[1].default_value = tuple(float(x) for x in sun_world)
    nt.links.new(norm.outputs["Vector"], dot.inputs[0])

    def math_node(op, *args):
        return _math(nt, op, *args)

    cosg = math_node("MINIMUM", dot.outputs["Value"], 1.0)
    gamma = math_node("MAXIMUM", math_node("ARCCOSINE", cosg), 1e-6)
    inner = math_node("EXPONENT", math_node("DIVIDE", -float(kappa), gamma))
    lobe = math_node("EXPONENT", math_node("MULTIPLY", inner, -float(beta)))
    path = nt.nodes.new("ShaderNodeLightPath")
    vis = math_node("MULTIPLY", lobe, path.outputs["Is Camera Ray"])
    if occluder is not None:  # clouds hide the disc
        vis = math_node("MULTIPLY", vis, math_node("SUBTRACT", 1.0, occluder))
    bg = nt.nodes.new("ShaderNodeBackground")
    bg.inputs["Color"].default_value = tuple(float(x) for x in w_sun) + (1.0,)
    nt.links.new(vis, bg.inputs["Strength"])
    add = nt.nodes.new("ShaderNodeAddShader")
    nt.links.new(sky_shader, add.inputs[0])
    nt.links.new(bg.outputs["Background"], add.inputs[1])
    nt.links.new(add.outputs["Shader"], out.inputs["Surface"])


def read_passes(path) -> dict:
    """Passes of a datagen render as float32 arrays (row 0 at the top)."""
    from estimator.exr import read_multilayer_exr

    raw = read_multilayer_exr(path)
    return {_PASS_ALIASES.get(k, k): v for k, v in raw.items()}


# Blender 5.0 multilayer EXR part names -> the short names used in code (and in Blender 4.x files)
_PASS_ALIASES = {"Diffuse Color": "DiffCol", "Diffuse Direct": "DiffDir", "Diffuse Indirect": "DiffInd"}
