"""The README picture of the add-on's use case (Fig. 4.10 / 4.17 of the reference): a virtual object lit by
the estimated sun and composited over the footage with its shadow, three ways side by side — lit by that
frame's own estimate, by the sequence's aggregated estimate, and by the true sun.

    python -m blender_addon.picture --sequence data/eval-seq/seq_000000 --frame 3 --out docs/composite.png
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sequence", required=True, help="a datagen sequence folder (poses.json + frames)")
    ap.add_argument("--frame", type=int, default=0, help="frame to composite onto")
    ap.add_argument("--out", required=True, help="PNG to write")
    ap.add_argument("--samples", type=int, default=64)
    a = ap.parse_args(argv)
    os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp())
    from PIL import Image, ImageDraw

    from datagen import blender_scene as bs
    from datagen._bpy import import_bpy
    from estimator.core.defaults import CROPS_PER_FRAME
    from estimator.core.four_stage import estimate_sequence
    from estimator.core.geometry import angular_error_deg
    from estimator.core.inference import card_work_width, load_model
    from estimator.footage import load_footage

    seq = Path(a.sequence)
    poses = json.loads((seq / "poses.json").read_text())
    fr = poses["frames"][a.frame]
    meta = json.loads(((seq / fr["image"]).parent / "meta.json").read_text())
    model = load_model()
    fo = load_footage(seq, seq / "poses.json", work_width=card_work_width(model), warn=lambda m: None)
    res = estimate_sequence(fo, model, CROPS_PER_FRAME, 0)
    truth = np.asarray(meta["sun_world"])
    suns = {"this frame's estimate": res.frames[a.frame].sun_world, "aggregated estimate": res.sun_world,
            "true sun": truth}
    plate = np.asarray(Image.open(seq / fr["image"]).convert("RGB"), dtype=np.float32) / 255.0
    h, w = plate.shape[:2]
    cam = meta["camera"]
    R = np.asarray(meta["R_world_from_camera"])
    loc = np.asarray(cam["location"])
    fwd = -R[:, 2]
    ahead = loc + 6.0 * np.array([fwd[0], fwd[1], 0.0]) / max(np.hypot(fwd[0], fwd[1]), 1e-6)
    panels = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, sun in suns.items():
            scene = bs.reset_scene()
            bs.setup_render(scene, w, h, a.samples, passes=False, denoise=True, filter_width_px=1.5)
            scene.render.film_transparent = True
            bs.add_camera(scene, R, loc, cam["hfov_deg"])
            bs.set_sky_blender(scene, sun, 3.0, "PREETHAM", strength=0.5)
            bs.add_sun_lamp(scene, sun, strength=1.6, angle_deg=1.0)
            bpy = import_bpy()

            bpy.ops.mesh.primitive_monkey_add(size=1.4, location=(ahead[0], ahead[1], 0.75))
            monkey = bpy.context.active_object
            monkey.rotation_euler = (0, 0, float(np.arctan2(-fwd[0], fwd[1])))  # face the camera
            bpy.ops.object.modifier_add(type="SUBSURF")
            mat = bpy.data.materials.new("grey")
            mat.use_nodes = True
            mat.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.6, 0.6, 0.6, 1)
            monkey.data.materials.append(mat)
            bpy.ops.mesh.primitive_plane_add(size=40, location=(ahead[0], ahead[1], 0.0))
            bpy.context.active_object.is_shadow_catcher = True
            scene.render.image_settings.media_type = "IMAGE"
            scene.render.image_settings.file_format = "PNG"
            scene.render.image_settings.color_mode = "RGBA"
            path = bs.render(scene, os.path.join(tmp, "r.png"))
            rgba = np.asarray(Image.open(path).convert("RGBA"), dtype=np.float32) / 255.0
            comp = rgba[..., :3] * rgba[..., 3:] + plate * (1 - rgba[..., 3:])  # straight alpha over the plate
            im = Image.fromarray(np.clip(comp * 255, 0, 255).astype(np.uint8))
            err = float(angular_error_deg(sun, truth))
            ImageDraw.Draw(im).text((6, 6), f"{label} ({err:.1f} deg off)" if label != "true sun" else label,
                                    fill=(255, 255, 255))
            panels.append(np.asarray(im))
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate(panels, axis=1)).save(out)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
