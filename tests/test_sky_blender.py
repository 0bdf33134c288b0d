"""Checks against Blender's own, independent Preetham sky, and the sky-image/lamp contract (tier 2: real bpy)."""

import numpy as np
import pytest

from estimator.core import sky
from estimator.core.geometry import angular_error_deg, sun_vector
from estimator.exr import read_multilayer_exr, write_exr

pytestmark = pytest.mark.slow  # Blender, training or the add-on: left out of `make test-fast`

W = 256


def _render_world(bs, scene, tmp_path, name):
    bs.setup_render(scene, W, W // 2, samples=4, passes=False)
    bs.add_panorama_camera(scene)
    return read_multilayer_exr(bs.render(scene, tmp_path / f"{name}.exr"))["Combined"][..., :3]


@pytest.mark.parametrize("elevation,turbidity", [(5, 2.0), (30, 5.0), (80, 8.0)])
def test_project_preetham_matches_blender_preetham(bpy_scene, tmp_path, elevation, turbidity):
    from datagen import blender_scene as bs

    sun = sun_vector(elevation, 140.0)
    bs.set_sky_blender(bpy_scene, sun, turbidity, "PREETHAM")
    blender = _render_world(bs, bpy_scene, tmp_path, "blender")

    scene = bs.reset_scene()
    ours_path = write_exr(tmp_path / "ours.exr", sky.render_preetham(1024, sun, turbidity))
    bs.set_sky_image(scene, ours_path, strength=bs.BLENDER_PREETHAM_SCALE)
    ours = _render_world(bs, scene, tmp_path, "ours")

    dirs = sky.equirect_directions(W)
    upper = dirs[..., 2] > 0.02
    lb, lo = sky.luminance(blender), sky.luminance(ours)
    corr = np.corrcoef(np.log(lb[upper]), np.log(lo[upper]))[0, 1]
    assert corr >= 0.99
    flat = dirs.reshape(-1, 3)
    peak_b = flat[np.argmax(np.where(upper, lb, 0))]
    peak_o = flat[np.argmax(np.where(upper, lo, 0))]
    assert angular_error_deg(peak_b, peak_o) < 1.0 + 360.0 / W  # within 1 deg plus one pixel
    assert np.median(lo[upper] / lb[upper]) == pytest.approx(1.0, rel=0.02)


def test_sky_image_sun_lies_where_the_lamp_points(bpy_scene, tmp_path):
    from datagen import blender_scene as bs

    params = sky.LMParams(sun_elevation_deg=33.0, sun_azimuth_deg=247.0, turbidity=3.0)
    lamp = bs.add_sun_lamp(bpy_scene, params.sun_dir)
    lamp_dir = bs.lamp_sun_direction(lamp)
    path = write_exr(tmp_path / "lm.exr", sky.render_lm(1024, params))
    bs.set_sky_image(bpy_scene, path)
    img = _render_world(bs, bpy_scene, tmp_path, "render_lm")
    brightest = sky.equirect_directions(W).reshape(-1, 3)[np.argmax(sky.luminance(img))]
    assert angular_error_deg(brightest, lamp_dir) < 1.0
    assert angular_error_deg(lamp_dir, params.sun_dir) < 1e-4
