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
elif scenario == "unoriented":
    # what an unoriented camera solve gives through the Camera Solver constraint: the first camera at the
    # identity, every other one relative to it (no floor set); and a plate that starts at scene frame 101
    clip.frame_start = 101
    scene.active_clip = clip
    for k, fr in enumerate(poses["frames"]):
        cam.matrix_world = matrix(R0.T @ np.asarray(fr["R_world_from_camera"]))
        cam.keyframe_insert("rotation_euler", frame=clip.frame_start + k)
    scene.sunlit.frame_count = clip.frame_duration
    scene.sunlit.method = "fused"
    out["run"] = run()
    out["lamp"] = lamp_dir()
    out["R0"] = R0.tolist()
    out["props"] = {k: getattr(scene.sunlit, k) for k in ("status", "pose_source", "warning", "elevation_deg")}
elif scenario == "solve":
    # a real camera solve of a rendered walk (detect, track, solve), then every pose source of the add-on
    from bl_ext.user_default.sunlit import frames as addon_frames  # noqa: E402
    from bl_ext.user_default.sunlit.estimator.core.geometry import level_from_cameras  # noqa: E402
    from bl_ext.user_default.sunlit.estimator.core.horizon import world_is_unoriented  # noqa: E402

    truth = [np.asarray(f["R_world_from_camera"]) for f in poses["frames"]]
    win = bpy.context.window_manager.windows[0]
    area = max(win.screen.areas, key=lambda a: a.width * a.height)
    area.type = "CLIP_EDITOR"
    space = area.spaces.active
    space.clip = clip
    region = next(r for r in area.regions if r.type == "WINDOW")
    scene.frame_start, scene.frame_end = 1, clip.frame_duration
    with bpy.context.temp_override(window=win, screen=win.screen, area=area, region=region, space_data=space,
                                   edit_movieclip=clip):
        scene.frame_set(1)
        ts = clip.tracking.settings
        ts.default_pattern_size, ts.default_search_size, ts.default_motion_model = 21, 61, "Loc"
        bpy.ops.clip.detect_features(threshold=0.1, min_distance=12, margin=16)
        bpy.ops.clip.track_markers(backwards=False, sequence=True)
        ob = clip.tracking.objects.active
        ob.keyframe_a, ob.keyframe_b = 1, 9
        ts.use_keyframe_selection = True
        ts.refine_intrinsics_focal_length = False
        bpy.ops.clip.solve_camera()
    rec = clip.tracking.reconstruction
    out["solve"] = {"valid": rec.is_valid, "error_px": rec.average_error, "cameras": len(rec.cameras),
                    "tracks": len(clip.tracking.tracks)}
    n = clip.frame_duration
    frames_all = list(range(1, n + 1))

    def rel_err(Rs):  # the poses against the truth, both relative to their first frame
        return [float(np.degrees(np.arccos(np.clip((np.trace((truth[0].T @ truth[i]).T @ (Rs[0].T @ Rs[i])) - 1) / 2,
                                                   -1, 1)))) for i in range(len(Rs))]

    def abs_err(Rs):
        return [float(np.degrees(np.arccos(np.clip((np.trace(truth[i].T @ Rs[i]) - 1) / 2, -1, 1))))
                for i in range(len(Rs))]

    # an unoriented solve (no floor set, the scene camera at the identity): leveled from the footage
    cam.matrix_world = Matrix.Identity(4)
    P, static, source = addon_frames.frame_poses(bpy.context, clip, frames_all)
    L, tilt = level_from_cameras(P)
    out["unoriented"] = {"source": source, "tilt": tilt, "leveled": L is not None, "rel_err": rel_err(P),
                         "verdict": world_is_unoriented(P)[0]}
    if L is not None:  # how far the leveled cameras' tilt is from the true cameras' tilt
        out["unoriented"]["tilt_err"] = [abs(float(np.degrees(np.arccos(np.clip((L @ R)[2, 1], -1, 1))))
                                             - float(np.degrees(np.arccos(np.clip(T[2, 1], -1, 1)))))
                                         for R, T in zip(P, truth)]
    # perfectly oriented by hand (as Set Floor/Origin/Axis would): the camera's own transform takes the solve's
    # first camera onto the true first pose, and the raw reconstruction path applies it
    R_rec0 = np.asarray(P[0])
    cam.matrix_world = matrix(truth[0] @ R_rec0.T)
    P, static, source = addon_frames.frame_poses(bpy.context, clip, frames_all)
    out["oriented"] = {"source": source, "abs_err": abs_err(P), "verdict": world_is_unoriented(P)[0]}
    # the same through the Camera Solver constraint
    con = cam.constraints.new("CAMERA_SOLVER")
    con.use_active_clip = False
    con.clip = clip
    Pc, _, source_c = addon_frames.frame_poses(bpy.context, clip, frames_all)
    out["constraint"] = {"source": source_c, "abs_err": abs_err(Pc)}
    cam.constraints.remove(con)
    # a plate that starts at scene frame 101: scene frames map to the solve's clip frames
    clip.frame_start = 101
    P101, _, _ = addon_frames.frame_poses(bpy.context, clip, [101, 112, 100 + n])
    out["start101"] = [float(np.degrees(np.arccos(np.clip((np.trace(truth[i].T @ R) - 1) / 2, -1, 1))))
                       for i, R in zip((0, 11, n - 1), P101)]
    try:
        addon_frames.frame_poses(bpy.context, clip, [100])
        out["outside"] = "ran"
    except Exception as exc:
        out["outside"] = str(exc)
elif scenario == "shadow":
    # a rendered pole plate seen by a static scene camera: Sun from Shadow with the exact clicks, for scripts
    truth = json.loads((seq_dir / "truth.json").read_text())
    scene.active_clip = clip
    cam.matrix_world = matrix(R0)
    scene.frame_set(clip.frame_start)
    try:
        r = bpy.ops.sunlit.sun_from_shadow(base=truth["base_px"], top=truth["top_px"], tip=truth["tip_px"])
        out["run"] = {"result": list(r)}
    except RuntimeError as exc:
        out["run"] = {"error": str(exc)}
    out["lamp"] = lamp_dir()
    out["truth"] = truth["sun_world"]
    out["props"] = {k: getattr(scene.sunlit, k) for k in ("confidence", "shadow_sigma_deg", "status", "pose_source",
                                                          "cues_summary", "elevation_deg", "warning")}
    try:  # a tip clicked on the sky is refused and changes nothing
        bpy.ops.sunlit.sun_from_shadow(base=truth["base_px"], top=truth["top_px"], tip=(truth["tip_px"][0], 1.0))
        out["bad"] = {"result": "ran"}
    except RuntimeError as exc:
        out["bad"] = {"error": str(exc)}
    out["lamp_after_bad"] = lamp_dir()
    try:  # without the points, a script is told what to give
        bpy.ops.sunlit.sun_from_shadow()
        out["none"] = {"result": "ran"}
    except RuntimeError as exc:
        out["none"] = {"error": str(exc)}
elif scenario == "unregister":
    module = next(a.module for a in bpy.context.preferences.addons if a.module.endswith("sunlit"))
    bpy.ops.preferences.addon_disable(module=module)
    out["scene_prop"] = hasattr(bpy.types.Scene, "sunlit")
    out["classes"] = [c for c in ("SUNLIT_OT_estimate_sun", "SUNLIT_OT_sun_from_shadow", "SUNLIT_PT_clip",
                                  "SUNLIT_PT_view3d") if hasattr(bpy.types, c)]
    out["ops"] = "estimate_sun" in dir(bpy.ops.sunlit)
print("RESULT " + json.dumps(out))
