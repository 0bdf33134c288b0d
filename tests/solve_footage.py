"""Footage for a real Blender camera solve in the tests (tests/addon_driver.py, scenario "solve"): textured
boxes on a textured ground seen along a 24-frame walk with a slow turn, rendered with Workbench (about 7 s;
Cycles would take minutes), with the true poses in poses.json. Runs inside a process that has bpy."""
import json
import math
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix


def noise_image(name, rng, size=256):
    img = bpy.data.images.new(name, size, size)
    base = rng.uniform(0, 1, (size // 8, size // 8, 3))
    px = np.kron(base, np.ones((8, 8, 1)))
    px = 0.5 * px + 0.5 * rng.uniform(0, 1, (size, size, 3))
    rgba = np.concatenate([px, np.ones((size, size, 1))], axis=2).astype(np.float32)
    img.pixels.foreach_set(rgba.ravel())
    img.pack()
    return img

def textured(obj, img):
    mat = bpy.data.materials.new(obj.name)
    mat.use_nodes = True
    nt = mat.node_tree
    tex = nt.nodes.new("ShaderNodeTexImage")
    tex.image = img
    nt.links.new(tex.outputs["Color"], nt.nodes["Principled BSDF"].inputs["Base Color"])
    obj.data.materials.append(mat)

def build_walk(out, frames=24, seed=0, size=(320, 240), hfov=60.0):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "FLAT"
    scene.display.shading.color_type = "TEXTURE"
    scene.render.resolution_x, scene.render.resolution_y = size
    scene.render.image_settings.file_format = "PNG"
    bpy.ops.mesh.primitive_plane_add(size=80, location=(0, 15, 0))
    ground = bpy.context.active_object
    for uv in ground.data.uv_layers.active.data:
        uv.uv = (uv.uv[0] * 8, uv.uv[1] * 8)
    textured(ground, noise_image("ground", rng))
    for k in range(14):
        x, y = rng.uniform(-9, 9), rng.uniform(6, 30)
        if abs(x) < 2.5:  # keep the path clear
            x += 5 * np.sign(x or 1)
        s = rng.uniform(1.0, 3.0)
        bpy.ops.mesh.primitive_cube_add(size=1, location=(x, y, s / 2), scale=(s, s, s * rng.uniform(1, 2.5)))
        cube = bpy.context.active_object
        textured(cube, noise_image(f"box{k}", rng))
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    cam.data.sensor_fit = "HORIZONTAL"
    cam.data.sensor_width = 36.0
    cam.data.angle = math.radians(hfov)
    scene.collection.objects.link(cam)
    scene.camera = cam
    entries = []
    cam.data.clip_start = 0.05
    for f in range(frames):
        yaw = -10 + 20 * f / (frames - 1)           # a slow turn while walking forward
        pitch = 2.0 * math.sin(f / 5)
        loc = (0.3 * math.sin(f / 7), 0.25 * f, 1.6)
        R = (Matrix.Rotation(math.radians(-yaw), 3, "Z") @ Matrix.Rotation(math.radians(90 + pitch), 3, "X"))
        cam.matrix_world = Matrix.Translation(loc) @ R.to_4x4()
        scene.render.filepath = str(out / f"{f + 1:04d}.png")
        bpy.ops.render.render(write_still=True)
        entries.append({"image": f"{f + 1:04d}.png", "R_world_from_camera": [list(r) for r in R]})
    (out / "poses.json").write_text(json.dumps({"hfov_deg": hfov, "frames": entries}))
    return out

