"""Setting the scene from an estimate: the Sun lamp, optionally a matching sky and a shadow catcher."""

import bpy
import numpy as np
from mathutils import Vector

from .estimator.core.errors import InputError

SHADOW_CATCHER = "Sunlit Shadow Catcher"


def check_sun_lamp(name: str = "") -> None:
    """Refuse a lamp name that names an object which is not a Sun lamp (before anything changes)."""
    name = name or "Sun"
    obj = bpy.data.objects.get(name)
    if obj is not None and (obj.type != "LIGHT" or obj.data.type != "SUN"):
        raise InputError(f"'{name}' exists but is not a Sun lamp: name another lamp or clear 'Sun lamp'")


def point_sun_lamp(scene, sun_world, name: str = ""):
    """Point (or create) the Sun lamp so that its local +Z is ``sun_world``; it shines down its -Z."""
    check_sun_lamp(name)
    name = name or "Sun"
    obj = bpy.data.objects.get(name)
    if obj is None:
        light = bpy.data.lights.new(name, type="SUN")
        light.energy = 4.0
        light.angle = 0.00925  # the real sun's 0.53 deg
        obj = bpy.data.objects.new(name, light)
        scene.collection.objects.link(obj)
    if obj.name not in scene.objects:
        scene.collection.objects.link(obj)
    obj.rotation_mode = "QUATERNION"
    obj.rotation_quaternion = Vector(tuple(float(x) for x in sun_world)).normalized().to_track_quat("Z", "Y")
    return obj


SUNLIT_SKY = "Sunlit Sky"


def _node_tree(world):
    if world.node_tree is None:
        world.use_nodes = True  # deprecated in 5.0, but the only way to give a world its tree
    return world.node_tree


def new_sky_world(scene, sun_world, turbidity: float):
    """A new world "Sunlit Sky" (Blender's Preetham sky, which is what the estimator's sky fit and the
    training renders use) made the scene's world; the old world stays in the file (with a fake user) to
    switch back to. A second estimate updates the same Sunlit Sky."""
    old = scene.world
    world = bpy.data.worlds.get(SUNLIT_SKY) or bpy.data.worlds.new(SUNLIT_SKY)
    nt = _node_tree(world)
    sky = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeTexSky"), None) or nt.nodes.new("ShaderNodeTexSky")
    sky.sky_type = "PREETHAM"
    sky.sun_direction = tuple(float(x) for x in sun_world)
    sky.turbidity = float(turbidity)
    bg = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeBackground"), None) or nt.nodes.new("ShaderNodeBackground")
    bg.inputs["Strength"].default_value = 1.0
    out = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputWorld"), None) or nt.nodes.new("ShaderNodeOutputWorld")
    nt.links.new(sky.outputs["Color"], bg.inputs["Color"])
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])
    if old is not None and old != world:
        old.use_fake_user = True
    scene.world = world
    return world


def _environment_nodes(tree, seen=None):
    """(tree, node) for every Environment Texture with an image, in groups too."""
    seen = seen if seen is not None else set()
    if tree is None or tree.as_pointer() in seen:
        return
    seen.add(tree.as_pointer())
    for node in tree.nodes:
        if node.bl_idname == "ShaderNodeTexEnvironment" and node.image is not None:
            yield tree, node
        elif node.bl_idname == "ShaderNodeGroup":
            yield from _environment_nodes(node.node_tree, seen)


def _mapping_for(tree, env):
    """The Mapping node feeding ``env``'s Vector, inserted (fed by what fed the texture, or by Generated
    coordinates) when there is none; returns (node, added)."""
    vec = env.inputs["Vector"]
    if vec.is_linked and vec.links[0].from_node.bl_idname == "ShaderNodeMapping":
        return vec.links[0].from_node, False
    mapping = tree.nodes.new("ShaderNodeMapping")
    mapping.name = mapping.label = "Sunlit Mapping"
    mapping.location = (env.location.x - 200, env.location.y)
    if vec.is_linked:
        src = vec.links[0].from_socket
        tree.links.remove(vec.links[0])
    else:
        coords = tree.nodes.new("ShaderNodeTexCoord")
        coords.location = (env.location.x - 400, env.location.y)
        src = coords.outputs["Generated"]
    tree.links.new(src, mapping.inputs["Vector"])
    tree.links.new(mapping.outputs["Vector"], vec)
    return mapping, True


def image_pixels(image) -> np.ndarray:
    """An image's pixels as float32 (H, W, 4), row 0 at the top."""
    w, h = image.size
    if w == 0 or h == 0:
        raise InputError(f"the environment image '{image.name}' has no pixels (is its file missing?)")
    px = np.empty(w * h * image.channels, dtype=np.float32)
    image.pixels.foreach_get(px)
    px = px.reshape(h, w, image.channels)[::-1]
    if image.channels < 3:
        px = np.repeat(px[..., :1], 3, axis=2)
    return px


def plan_hdri(scene):
    """What turning the HDRI needs, read without changing anything: (tree, Environment Texture node, its
    pixels, the image's sun). Raises InputError for anything that would refuse (no image, not 2:1, no
    distinct sun, a Mapping rotation driven by a link)."""
    from .estimator.core.world import find_image_sun

    world = scene.world
    found = list(_environment_nodes(world.node_tree if world is not None else None))
    if not found:
        raise InputError("'Turn the HDRI' needs a world with an Environment Texture that has an image; "
                         "use 'New Sunlit Sky' instead")
    tree, env = found[0]
    px = image_pixels(env.image)
    if px.shape[1] != 2 * px.shape[0]:
        raise InputError(f"the environment image '{env.image.name}' is {px.shape[1]} x {px.shape[0]}, not an "
                         "equirectangular 2:1 panorama")
    sun = find_image_sun(px[..., :3])
    if not sun.compact:
        raise InputError(f"the environment image '{env.image.name}' has no distinct sun to turn onto the "
                         "estimate (overcast or sun hidden); use 'New Sunlit Sky', or turn it by hand")
    vec = env.inputs["Vector"]
    if vec.is_linked and vec.links[0].from_node.bl_idname == "ShaderNodeMapping":
        mapping = vec.links[0].from_node
        if mapping.inputs["Rotation"].is_linked:
            raise InputError(f"the Mapping node '{mapping.name}' has its rotation driven by a link; unlink it "
                             "first")
    return tree, env, px, sun


def align_hdri(scene, sun_world, plan=None):
    """Turn the world's environment image about the vertical, through its Mapping node (one is added if
    none), so that the image's own sun lands on the estimated azimuth. Nothing else in the node tree
    changes. ``plan`` is :func:`plan_hdri`'s (read here when not given). Returns (world.Alignment,
    world.ImageSun, the image's sky irradiance without its sun)."""
    from .estimator.core.world import align_mapping, euler_xyz_matrix, image_sky_irradiance, matrix_euler_xyz

    tree, env, px, sun = plan if plan is not None else plan_hdri(scene)
    mapping, _ = _mapping_for(tree, env)
    rot = mapping.inputs["Rotation"]
    inverse = mapping.vector_type == "TEXTURE"  # that type applies the inverse rotation
    start = tuple(rot.default_value)
    if inverse:
        start = matrix_euler_xyz(euler_xyz_matrix(start).T)
    a = align_mapping(start, sun.direction, sun_world)
    new = matrix_euler_xyz(euler_xyz_matrix(a.rotation_euler).T) if inverse else a.rotation_euler
    rot.default_value = tuple(float(x) for x in new)
    return a, sun, image_sky_irradiance(px[..., :3], sun)


def match_lamp(lamp_obj, sun_world, turbidity: float, sky: dict | None, hdri_sky_irradiance: float | None = None):
    """Strength, colour and angular size of the Sun lamp from the estimate (estimator.core.world.sun_lamp). With
    an HDRI world, the strength follows the image's own sky irradiance instead of Blender's Preetham sky."""
    import math

    from .estimator.core.world import preetham_sky_irradiance, sun_lamp

    lamp = sun_lamp(sun_world, turbidity, sky)
    strength = lamp.strength
    if hdri_sky_irradiance is not None:
        strength *= hdri_sky_irradiance / max(preetham_sky_irradiance(sun_world, turbidity), 1e-12)
    peak = max(lamp.colour)
    lamp_obj.data.energy = float(strength * peak)
    lamp_obj.data.color = tuple(float(c / peak) for c in lamp.colour)
    lamp_obj.data.angle = math.radians(lamp.angle_deg)
    return lamp, strength * peak


def add_shadow_catcher(scene, size: float = 40.0):
    obj = bpy.data.objects.get(SHADOW_CATCHER)
    if obj is None:
        mesh = bpy.data.meshes.new(SHADOW_CATCHER)
        h = size / 2
        mesh.from_pydata([(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)], [], [(0, 1, 2, 3)])
        obj = bpy.data.objects.new(SHADOW_CATCHER, mesh)
        scene.collection.objects.link(obj)
    obj.is_shadow_catcher = True
    return obj


def place_by_time(props, sun_world):
    """The solar position of the panel's place and time (numpy, estimator.core.solar) fixes the elevation;
    the estimate keeps its azimuth and gives the scene's north."""
    from .estimator.core.solar import solar_position_noaa
    from .estimator.core.world import place_sun

    if not props.time_text.strip():
        raise InputError("'Place and time' is on but the time is empty: enter it (ISO 8601 with its UTC offset, "
                         "e.g. 2024-06-21T09:30:00+02:00) or turn 'Place and time' off")
    pos = solar_position_noaa(props.latitude, props.longitude, props.time_text)
    if pos.elevation_deg <= 0:
        raise InputError(f"at that place and time the sun is {pos.elevation_deg:.1f}° below the horizon: "
                         "check the time and its UTC offset")
    return place_sun(sun_world, pos.elevation_deg, pos.azimuth_deg)


def apply_result(scene, props, result, static: bool, headline: str | None = None) -> None:
    """One place that changes the scene, so an estimate is a single undo step. Everything that can refuse is
    checked first, before anything changes: an unoriented solve's options that need a vertical, place and time
    (no time, the sun below the horizon), the HDRI (no image, no distinct sun, a driven Mapping) and the lamp
    name (an object that is not a Sun lamp). ``result.pose_source`` (where the poses came from) goes into the
    status; ``headline`` replaces its first part. A sun below the horizon is set but said, in the status and in
    ``props.warning``."""
    notes = []
    warnings = []
    placement = None
    horizon_up = np.asarray(getattr(result, "up_world", (0.0, 0.0, 1.0)), dtype=np.float64)
    leveled = not np.allclose(horizon_up, (0.0, 0.0, 1.0), atol=1e-9)
    if leveled:  # the scene's +Z is not up: what needs a vertical cannot be set in it
        wants = [w for w, on in (("'Place and time'", props.use_place_time),
                                 ("'New Sunlit Sky'", props.world_mode == "NEW"),
                                 ("'Turn the HDRI'", props.world_mode == "ALIGN")) if on]
        if wants:
            raise InputError(f"{' and '.join(wants)} need an oriented scene, and this camera solve is not oriented: "
                             f"Set Floor in the Movie Clip Editor (Solve > Orientation) first, or turn them off")
    if props.use_place_time:
        placement = place_by_time(props, result.sun_world)
        notes.append(f"solar elevation {placement.solar_elevation_deg:.1f}° at the footage's azimuth; north "
                     f"{placement.north_deg:.1f}° clockwise from +Y")
    sun_world = placement.sun_world if placement else result.sun_world
    below = float(np.degrees(np.arcsin(np.clip(np.dot(np.asarray(sun_world, dtype=np.float64), horizon_up), -1, 1))))
    if below < 0:
        warnings.append(f"the sun is set {-below:.1f}° below the horizon: check the camera's orientation (Set "
                        f"Floor in the Movie Clip Editor) or the estimate; the lamp lights the scene from below")
    hdri_plan = plan_hdri(scene) if props.world_mode == "ALIGN" else None
    check_sun_lamp(props.sun_object)
    # from here on the scene changes, and nothing refuses
    hdri_e = None
    if hdri_plan is not None:
        a, img_sun, hdri_e = align_hdri(scene, sun_world, hdri_plan)
        notes.append(f"HDRI turned {a.turn_deg:+.1f}° about Z; its sun lies {a.elevation_difference_deg:+.1f}° "
                     "from the estimate's elevation")
        props.hdri_elevation_difference_deg = float(a.elevation_difference_deg)
    lamp = point_sun_lamp(scene, sun_world, props.sun_object)
    props.sun_object = lamp.name
    props.sun_world = tuple(float(x) for x in sun_world)
    props.elevation_deg = float(placement.solar_elevation_deg if placement else result.elevation_deg)
    props.azimuth_deg = float(result.azimuth_deg)
    props.spread_deg = float(result.spread_deg)
    props.frames_used = len(result.frames)
    props.static_camera = bool(static)
    props.has_result = True
    props.has_placement = placement is not None
    if placement:
        props.north_deg = placement.north_deg
        props.solar_elevation_deg = placement.solar_elevation_deg
        props.place_elevation_difference_deg = placement.elevation_difference_deg
    conf = getattr(result, "confidence", None)
    props.confidence = -1.0 if conf is None else float(conf)
    props.uncertain = bool(getattr(result, "uncertain", False))
    props.uncertain_reasons = "; ".join(getattr(result, "uncertain_reasons", []) or [])
    props.cues_summary = ", ".join(f"{c.name} {c.weight:.2f}" if c.fired else f"{c.name} -"
                                   for c in getattr(result, "cues", []) or [])
    sky = getattr(result, "sky", None)
    if sky:  # the end-to-end method estimates the Lalonde-Matthews sky too
        props.turbidity = float(sky["turbidity"])
    if props.world_mode == "NEW":
        new_sky_world(scene, sun_world, props.turbidity)
        notes.append(f"world '{SUNLIT_SKY}'")
    if props.match_lamp:  # the strength and colour follow the elevation: about the footage's own vertical
        level_sun = np.asarray(sun_world, dtype=np.float64)
        if leveled:
            from .estimator.core.geometry import rotation_between

            level_sun = rotation_between(horizon_up, np.array([0.0, 0.0, 1.0])) @ level_sun
        lamp_fit, energy = match_lamp(lamp, level_sun, props.turbidity, sky, hdri_e)
        notes.append(f"lamp {energy:.2f} W/m², {lamp_fit.angle_deg:.2f}° across, from {lamp_fit.source}")
    if props.add_shadow_catcher:
        add_shadow_catcher(scene)
    source = getattr(result, "pose_source", "") or ""
    props.pose_source = source
    warnings.extend(getattr(result, "pose_warnings", []) or [])
    props.warning = "; ".join(warnings)
    head = headline or (f"elevation {result.elevation_deg:.1f}°, azimuth {result.azimuth_deg:.1f}°, spread "
                        f"{result.spread_deg:.1f}° over {len(result.frames)} frames ({result.method})")
    props.status = (("WARNING: " + "; ".join(warnings) + "; " if warnings else "") + head
                    + (f"; confidence {conf:.2f}" if conf is not None else "")
                    + ("; UNCERTAIN" if props.uncertain else "")
                    + (f"; poses: {source}" if source else "")
                    + (" (static camera: world = scene camera orientation)" if static and not source else "")
                    + "".join(f"; {n}" for n in notes))
