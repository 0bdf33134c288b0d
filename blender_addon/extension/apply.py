"""Setting the scene from an estimate: the Sun lamp, optionally a matching sky and a shadow catcher."""

import bpy
from mathutils import Vector

SHADOW_CATCHER = "Sunlit Shadow Catcher"


def point_sun_lamp(scene, sun_world, name: str = ""):
    """Point (or create) the Sun lamp so that its local +Z is ``sun_world``; it shines down its -Z."""
    name = name or "Sun"
    obj = bpy.data.objects.get(name)
    if obj is None or obj.type != "LIGHT" or obj.data.type != "SUN":
        if obj is not None:
            raise ValueError(f"'{name}' exists but is not a Sun lamp")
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


def set_sky(scene, sun_world, turbidity: float) -> None:
    """World = Blender's PREETHAM sky for the same sun (it matches the project's Appendix A sky)."""
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.use_nodes = True
    nt = world.node_tree
    sky = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeTexSky"), None) or nt.nodes.new("ShaderNodeTexSky")
    sky.sky_type = "PREETHAM"
    sky.sun_direction = tuple(float(x) for x in sun_world)
    sky.turbidity = float(turbidity)
    bg = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeBackground"), None) or nt.nodes.new("ShaderNodeBackground")
    out = next((n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputWorld"), None) or nt.nodes.new("ShaderNodeOutputWorld")
    nt.links.new(sky.outputs["Color"], bg.inputs["Color"])
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])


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


def apply_result(scene, props, result, static: bool) -> None:
    """One place that changes the scene, so an estimate is a single undo step."""
    lamp = point_sun_lamp(scene, result.sun_world, props.sun_object)
    props.sun_object = lamp.name
    props.sun_world = tuple(float(x) for x in result.sun_world)
    props.elevation_deg = float(result.elevation_deg)
    props.azimuth_deg = float(result.azimuth_deg)
    props.spread_deg = float(result.spread_deg)
    props.frames_used = len(result.frames)
    props.static_camera = bool(static)
    props.has_result = True
    conf = getattr(result, "confidence", None)
    props.confidence = -1.0 if conf is None else float(conf)
    props.uncertain = bool(getattr(result, "uncertain", False))
    props.uncertain_reasons = "; ".join(getattr(result, "uncertain_reasons", []) or [])
    props.cues_summary = ", ".join(f"{c.name} {c.weight:.2f}" if c.fired else f"{c.name} -"
                                   for c in getattr(result, "cues", []) or [])
    if getattr(result, "sky", None):  # the end-to-end method estimates the Lalonde-Matthews sky too
        props.turbidity = float(result.sky["turbidity"])
    if props.set_world:
        set_sky(scene, result.sun_world, props.turbidity)
    if props.add_shadow_catcher:
        add_shadow_catcher(scene)
    props.status = (f"elevation {result.elevation_deg:.1f}°, azimuth {result.azimuth_deg:.1f}°, spread "
                    f"{result.spread_deg:.1f}° over {len(result.frames)} frames ({result.method})"
                    + (f"; confidence {conf:.2f}" if conf is not None else "")
                    + ("; UNCERTAIN" if props.uncertain else "")
                    + (" (static camera: world = scene camera orientation)" if static else ""))
