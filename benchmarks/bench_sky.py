"""Project Preetham sky (Appendix A) against Blender's own PREETHAM sky, rendered through the same panorama
camera: log-luminance correlation over the upper hemisphere, brightest-direction agreement, and scale."""

import os
import sys
import tempfile

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp())
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import numpy as np  # noqa: E402

from datagen import blender_scene as bs  # noqa: E402
from estimator.core import sky  # noqa: E402
from estimator.core.geometry import angular_error_deg, sun_vector  # noqa: E402
from estimator.exr import read_multilayer_exr, write_exr  # noqa: E402

W = 512


def render(tmp, name, setup):
    scene = bs.reset_scene()
    setup(scene)
    bs.setup_render(scene, W, W // 2, samples=4, passes=False)
    bs.add_panorama_camera(scene)
    return read_multilayer_exr(bs.render(scene, os.path.join(tmp, f"{name}.exr")))["Combined"][..., :3]


def main():
    dirs = sky.equirect_directions(W)
    upper = dirs[..., 2] > 0.02
    flat = dirs.reshape(-1, 3)
    print(f"{'elev':>5} {'turb':>5} {'corr(log L)':>12} {'peak diff deg':>14} {'scale ours/blender':>19}")
    with tempfile.TemporaryDirectory() as tmp:
        for el in (5, 20, 45, 80):
            for T in (2.0, 4.0, 8.0):
                s = sun_vector(el, 140.0)
                b = render(tmp, "b", lambda sc: bs.set_sky_blender(sc, s, T, "PREETHAM"))
                path = write_exr(os.path.join(tmp, "o_src.exr"), sky.render_preetham(2048, s, T))
                o = render(tmp, "o", lambda sc: bs.set_sky_image(sc, path, bs.BLENDER_PREETHAM_SCALE))
                lb, lo = sky.luminance(b), sky.luminance(o)
                corr = np.corrcoef(np.log(lb[upper]), np.log(lo[upper]))[0, 1]
                pb = flat[np.argmax(np.where(upper, lb, 0))]
                po = flat[np.argmax(np.where(upper, lo, 0))]
                print(f"{el:5.0f} {T:5.1f} {corr:12.5f} {float(angular_error_deg(pb, po)):14.2f} "
                      f"{np.median(lo[upper] / lb[upper]):19.4f}")
    print(f"(pixel pitch {360 / W:.2f} deg; Blender PREETHAM = {bs.BLENDER_PREETHAM_SCALE} x Appendix A in kcd/m^2)")


if __name__ == "__main__":
    main()
