"""Drives the installed Sunlit extension inside a fresh Blender (pip bpy) process; prints one JSON line.

Usage: python addon_driver.py ZIP SEQ_DIR SCENARIO  (run by tests/test_addon.py)
"""

import json
import math
import sys
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix

zip_path, seq_dir, scenario = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
out = {}
bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
out["installed"] = hasattr(bpy.types.Scene, "sunlit") and "SUNLIT_OT_estimate_sun" in dir(bpy.types)
scene = bpy.context.scene
for o in list(scene.objects):
    bpy.data.objects.remove(o)
poses = json.loads((seq_dir / "poses.json").read_text())
clip = bpy.data.movieclips.load(str(seq_dir / poses["frames"][0]["image"]))
clip.tracking.camera.sensor_width = 36.0
clip.tracking.camera.focal_length = 18.0 / math.tan(math.radians(poses["hfov_deg"]) / 2)
out["clip_frames"] = clip.frame_duration
cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
scene.collection.objects.link(cam)
scene.camera = cam
R0 = np.asarray(poses["frames"][0]["R_world_from_camera"])


def matrix(R):
    return Matrix([list(R[0]) + [0], list(R[1]) + [0], list(R[2]) + [0], [0, 0, 0, 1]])


def lamp_dir(name="Sun"):
    bpy.context.view_layer.update()
    m = bpy.data.objects[name].matrix_world
    return [m[0][2], m[1][2], m[2][2]]


def animate_camera_along_poses():
    """Keyframe the camera along the plate's poses and estimate from every frame of the clip."""
    scene.active_clip = clip
    for k, fr in enumerate(poses["frames"]):
        cam.matrix_world = matrix(np.asarray(fr["R_world_from_camera"]))
        cam.keyframe_insert("rotation_euler", frame=clip.frame_start + k)
    scene.sunlit.frame_count = clip.frame_duration


def run(**kw):
    try:
        r = bpy.ops.sunlit.estimate_sun(blocking=True, **kw)
        return {"result": list(r)}
    except RuntimeError as exc:
        return {"error": str(exc)}


if scenario == "static":
    scene.active_clip = clip
    scene.sunlit.method = "four-stage"  # the frame convention; the fused cues read the scene camera's horizon
    cam.matrix_world = matrix(R0)
    scene.sunlit.frame_count = clip.frame_duration
    out["run"] = run()
    out["lamp"] = lamp_dir()
    out["props"] = {k: getattr(scene.sunlit, k) for k in ("elevation_deg", "azimuth_deg", "spread_deg", "static_camera")}
    out["sun_world"] = list(scene.sunlit.sun_world)
    out["R0"] = R0.tolist()
elif scenario == "animated":
    animate_camera_along_poses()
    scene.world = bpy.data.worlds.new("Artist World")
    scene.sunlit.world_mode = "NEW"
    scene.sunlit.add_shadow_catcher = True
    out["run"] = run()
    out["lamp"] = lamp_dir()
    out["static"] = scene.sunlit.static_camera
    sky = [n for n in scene.world.node_tree.nodes if n.bl_idname == "ShaderNodeTexSky"]
    out["sky_dir"] = list(sky[0].sun_direction) if sky else None
    out["world"] = scene.world.name
    out["old_world_kept"] = bool(bpy.data.worlds.get("Artist World") and bpy.data.worlds["Artist World"].use_fake_user)
    light = bpy.data.objects["Sun"].data
    out["lamp_energy"], out["lamp_angle"], out["lamp_color"] = light.energy, light.angle, list(light.color)
    out["status"] = scene.sunlit.status
    out["catcher"] = bool(bpy.data.objects.get("Sunlit Shadow Catcher") and bpy.data.objects["Sunlit Shadow Catcher"].is_shadow_catcher)
elif scenario == "e2e":
    animate_camera_along_poses()
    scene.sunlit.method = "e2e"
    scene.sunlit.world_mode = "NEW"
    scene.sunlit.turbidity = 9.5
    out["run"] = run()
    out["lamp"] = lamp_dir()
    out["turbidity"] = scene.sunlit.turbidity
    out["status"] = scene.sunlit.status
    sky = [n for n in scene.world.node_tree.nodes if n.bl_idname == "ShaderNodeTexSky"] if scene.world else []
    out["sky_turbidity"] = sky[0].turbidity if sky else None
elif scenario == "fused":
    animate_camera_along_poses()
    scene.sunlit.method = "fused"
    out["run"] = run()
    out["lamp"] = lamp_dir()
    out["props"] = {k: getattr(scene.sunlit, k) for k in ("confidence", "uncertain", "uncertain_reasons",
                                                          "cues_summary", "status")}
    area = bpy.context.window_manager.windows[0].screen.areas[0]  # the panel draws its words without error
    area.type = "VIEW_3D"
    from bl_ext.user_default.sunlit import ui  # noqa: E402

    class _Layout:  # records what the panel would show
        def __init__(self):
            self.texts = []

        def __getattr__(self, name):
            def f(*a, **k):
                if "text" in k:
                    self.texts.append(k["text"])
                return self
            return f

    lay = _Layout()
    ui.draw_panel(lay, bpy.context)
    out["panel"] = lay.texts
    scene.sunlit.add_shadow_catcher = True
    scene.render.engine = "BLENDER_EEVEE"  # an EEVEE user is told what the catcher needs
    lay = _Layout()
    ui.draw_panel(lay, bpy.context)
    out["panel_eevee"] = lay.texts
    scene.render.engine = "CYCLES"
    lay = _Layout()
    ui.draw_panel(lay, bpy.context)
    out["panel_cycles"] = lay.texts
elif scenario == "job":
    # the modal path, stepped the way the window manager's timer steps it
    from bl_ext.user_default.sunlit import job as jobmod  # noqa: E402

    animate_camera_along_poses()
    scene.sunlit.method = "e2e"
    j = jobmod.EstimateJob(bpy.context, scene.sunlit)
    prog, states = [j.progress], [j.state]
    while not j.step():
        prog.append(j.progress)
        states.append(j.state)
    prog.append(j.progress)
    out["progress"] = prog
    out["states"] = sorted(set(states)) + [j.state]
    out["job_sun"] = [float(x) for x in j.result.sun_world]
    out["run"] = run()  # the blocking path on the same scene
    out["lamp"] = lamp_dir()
    # cancel while reading: nothing changes in the scene
    before = sorted(o.name for o in scene.objects)
    j2 = jobmod.EstimateJob(bpy.context, scene.sunlit)
    j2.step()
    j2.cancel()
    while not j2.step():
        pass
    out["cancel_state"] = j2.state
    out["cancel_objects_same"] = sorted(o.name for o in scene.objects) == before
    # a frame that disappears while reading: the job fails with the frame's name
    last = seq_dir / poses["frames"][-1]["image"]
    data = last.read_bytes()
    j3 = jobmod.EstimateJob(bpy.context, scene.sunlit)
    last.unlink()
    while not j3.step():
        pass
    last.write_bytes(data)
    out["fail_state"], out["fail_error"] = j3.state, j3.error
    # the redo panel shows nothing to tweak
    rna = bpy.ops.sunlit.estimate_sun.get_rna_type().properties
    out["hidden"] = {k: bool(rna[k].is_hidden) for k in ("blocking", "clip")}
elif scenario == "errors":
    before = sorted(o.name for o in scene.objects)
    out["no_clip"] = run()
    scene.active_clip = clip
    scene.sunlit.frame_count = clip.frame_duration + 5
    out["short"] = run()
    scene.sunlit.frame_count = clip.frame_duration
    scene.sunlit.clip_name = "nope"
    out["bad_name"] = run()
    scene.sunlit.clip_name = ""
    addon = next(a for a in bpy.context.preferences.addons if a.module.endswith("sunlit"))
    bad = seq_dir / "corrupt.onnx"
    bad.write_bytes(b"not a model")
    addon.preferences.model_path = str(bad)
    out["bad_model"] = run()
    addon.preferences.model_path = str(seq_dir / "missing.onnx")
    out["missing_model"] = run()
    addon.preferences.model_path = ""
    last = seq_dir / poses["frames"][-1]["image"]
    data = last.read_bytes()
    last.unlink()
    out["missing_frame"] = run()
    last.write_bytes(data)
    out["after"] = sorted(o.name for o in scene.objects)
    out["before"] = before
    out["has_result"] = scene.sunlit.has_result
elif scenario == "hdri":
    # an artist's HDRI world: the Environment Texture inside a node group, behind a Mapping node that is
    # already turned; only that rotation may change
    import os

    animate_camera_along_poses()
    world = bpy.data.worlds.new("Artist HDRI")
    world.use_nodes = True
    scene.world = world
    nt = world.node_tree
    group = bpy.data.node_groups.new("HDRI Group", "ShaderNodeTree")
    group.interface.new_socket("Color", in_out="OUTPUT", socket_type="NodeSocketColor")
    g_out = group.nodes.new("NodeGroupOutput")
    coords = group.nodes.new("ShaderNodeTexCoord")
    mapping = group.nodes.new("ShaderNodeMapping")
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, 0.7)
    env = group.nodes.new("ShaderNodeTexEnvironment")
    env.image = bpy.data.images.load(os.environ["SUNLIT_TEST_HDRI"])
    group.links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
    group.links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    group.links.new(env.outputs["Color"], g_out.inputs["Color"])
    gnode = nt.nodes.new("ShaderNodeGroup")
    gnode.node_tree = group
    bg = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeBackground")
    nt.links.new(gnode.outputs["Color"], bg.inputs["Color"])

    def snapshot():
        rows = []
        for tree in (nt, group):
            for n in tree.nodes:
                vals = {i.identifier: (list(i.default_value) if hasattr(i.default_value, "__len__") else i.default_value)
                        for i in n.inputs if hasattr(i, "default_value")
                        and not (n.bl_idname == "ShaderNodeMapping" and i.identifier == "Rotation")}
                rows.append([tree.name, n.name, n.bl_idname, json.dumps(vals, sort_keys=True, default=str)])
            rows += [[tree.name, "link", l.from_node.name, l.to_node.name] for l in tree.links]
        return sorted(rows)

    before = snapshot()
    scene.sunlit.world_mode = "ALIGN"
    # a lamp name that is not a Sun lamp refuses before the HDRI turns (everything is checked first)
    cube = bpy.data.objects.new("Not A Lamp", bpy.data.meshes.new("Not A Lamp"))
    scene.collection.objects.link(cube)
    scene.sunlit.sun_object = cube.name
    out["not_a_lamp"] = run()
    out["not_a_lamp_rotation"] = list(mapping.inputs["Rotation"].default_value)
    out["not_a_lamp_same_nodes"] = snapshot() == before and "Sun" not in bpy.data.objects
    scene.sunlit.sun_object = ""
    out["run"] = run()
    out["same_nodes"] = snapshot() == before
    out["world"] = scene.world.name
    out["rotation"] = list(mapping.inputs["Rotation"].default_value)
    out["sun_world"] = list(scene.sunlit.sun_world)
    out["elevation_difference"] = scene.sunlit.hdri_elevation_difference_deg
    out["status"] = scene.sunlit.status
    out["lamp_energy"] = bpy.data.objects["Sun"].data.energy
    # an overcast HDRI has no sun to turn: a clear error and nothing changes
    rot = list(mapping.inputs["Rotation"].default_value)
    env.image = bpy.data.images.load(os.environ["SUNLIT_TEST_OVERCAST"])
    out["overcast"] = run()
    out["overcast_rotation_same"] = list(mapping.inputs["Rotation"].default_value) == rot
elif scenario == "movie":
    # the same frames as an image sequence and as an .mp4 movie clip
    import os

    animate_camera_along_poses()
    out["run_sequence"] = run()
    out["sun_sequence"] = list(scene.sunlit.sun_world)
    movie = bpy.data.movieclips.load(os.environ["SUNLIT_TEST_MOVIE"])
    movie.tracking.camera.sensor_width = clip.tracking.camera.sensor_width
    movie.tracking.camera.focal_length = clip.tracking.camera.focal_length
    movie.frame_start = clip.frame_start
    out["movie_source"], out["movie_frames"] = movie.source, movie.frame_duration
    scene.active_clip = movie
    out["run_movie"] = run()
    out["sun_movie"] = list(scene.sunlit.sun_world)
    out["status"] = scene.sunlit.status
    # where and when, filled from the movie's own metadata: the solar position fixes the elevation
    scene.sunlit.use_place_time = True
    out["run_placed"] = run()
    out["placed"] = {k: getattr(scene.sunlit, k) for k in ("time_text", "latitude", "longitude", "north_deg",
                                                           "solar_elevation_deg", "has_placement")}
    out["lamp_placed"] = lamp_dir()
    scene.sunlit.time_text = "2024-06-21T23:30:00+02:00"  # night in Paris: refused, nothing changes
    out["run_night"] = run()
    out["lamp_after_night"] = lamp_dir()
elif scenario == "unregister":
    module = next(a.module for a in bpy.context.preferences.addons if a.module.endswith("sunlit"))
    bpy.ops.preferences.addon_disable(module=module)
    out["scene_prop"] = hasattr(bpy.types.Scene, "sunlit")
    out["classes"] = [c for c in ("SUNLIT_OT_estimate_sun", "SUNLIT_PT_clip", "SUNLIT_PT_view3d") if hasattr(bpy.types, c)]
    out["ops"] = "estimate_sun" in dir(bpy.ops.sunlit)
print("RESULT " + json.dumps(out))
