"""Matching a World and a Sun lamp to an estimate (estimator.core.world): the HDRI's sun, the Mapping rotation,
the lamp's strength against pvlib's clear-sky model."""

import math

import numpy as np
import pytest

from estimator.core.geometry import angular_error_deg, elevation_azimuth, sun_vector
from estimator.core.sky import LMParams, render_lm
from estimator.core.world import (
    align_mapping,
    euler_xyz_matrix,
    find_image_sun,
    ineichen_clear_sky,
    matrix_euler_xyz,
    sun_lamp,
)


def _hdri(el, az, width=512, turbidity=3.0):
    return render_lm(width, LMParams(el, az, turbidity, (6e4, 5.5e4, 5e4), (0.5, 0.6, 0.8), 150.0, 0.02))


@pytest.mark.parametrize("el,az", [(35.0, 120.0), (8.0, 359.0), (70.0, 2.0)])
def test_finds_the_sun_of_an_environment_image(el, az):
    sun = find_image_sun(_hdri(el, az, 1024), max_width=512)
    assert sun.compact and angular_error_deg(sun.direction, sun_vector(el, az)) < 1.0


def test_an_overcast_image_has_no_compact_sun():
    sky = render_lm(256, LMParams(40.0, 90.0, 8.0, (0.0, 0.0, 0.0), (0.5, 0.5, 0.5), 150.0, 0.02))
    assert not find_image_sun(sky).compact


def test_euler_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(20):
        e = rng.uniform(-1.5, 1.5, 3)
        assert np.allclose(euler_xyz_matrix(matrix_euler_xyz(euler_xyz_matrix(e))), euler_xyz_matrix(e), atol=1e-9)


@pytest.mark.parametrize("start", [(0.0, 0.0, 0.0), (0.0, 0.0, 2.0), (0.1, -0.05, -1.0)])
def test_mapping_turn_puts_the_image_sun_on_the_estimated_azimuth_and_keeps_the_tilt(start):
    texture_sun = sun_vector(30.0, 200.0)
    target = sun_vector(45.0, 75.0)
    a = align_mapping(start, texture_sun, target)
    R = euler_xyz_matrix(a.rotation_euler)
    world_sun = R.T @ texture_sun  # the node maps world d to texture R d
    el, az = elevation_azimuth(world_sun)
    assert abs((az - 75.0 + 180) % 360 - 180) < 1e-6 and abs(a.azimuth_difference_deg) < 1e-6
    before = elevation_azimuth(euler_xyz_matrix(start).T @ texture_sun)[0]
    assert abs(el - before) < 1e-6 and abs(a.elevation_difference_deg - (before - 45.0)) < 1e-6
    # only a turn about world Z was added: the old rotation's tilt is kept
    turn = euler_xyz_matrix(start).T @ R
    assert np.allclose(turn[2], [0, 0, 1], atol=1e-9)


def test_clear_sky_matches_pvlib_ineichen():
    pd = pytest.importorskip("pandas")
    from pvlib import atmosphere, clearsky

    for el, tl in [(5.0, 2.0), (20.0, 3.0), (45.0, 4.5), (80.0, 6.0)]:
        am_ky = atmosphere.get_relative_airmass(90 - el, model="kastenyoung1989")
        ref = clearsky.ineichen(pd.Series([90 - el]), pd.Series([am_ky]), tl, altitude=0, dni_extra=1366.1)
        ghi, dni, dhi = ineichen_clear_sky(el, tl)
        assert ghi == pytest.approx(float(ref["ghi"].iloc[0]), rel=1e-3)
        assert dni == pytest.approx(float(ref["dni"].iloc[0]), rel=1e-3)
        assert dhi == pytest.approx(float(ref["dhi"].iloc[0]), rel=1e-2, abs=0.5)


def test_sun_lamp_is_weaker_and_warmer_near_the_horizon_and_follows_the_e2e_sky():
    high, low = sun_lamp(sun_vector(60.0, 0.0), 3.0), sun_lamp(sun_vector(5.0, 0.0), 3.0)
    assert high.direct_to_diffuse > 3 * low.direct_to_diffuse > 0
    assert low.colour[2] < low.colour[0] and high.angle_deg == pytest.approx(0.53)
    # training renders draw direct-to-diffuse 1.5 to 6: a clear high sun lies in that range
    assert 1.5 < high.direct_to_diffuse < 10
    sky = {"w_sun": [3e4, 2.8e4, 2.5e4], "w_sky": [0.3, 0.35, 0.45], "beta": 150.0, "kappa": 0.03, "turbidity": 3.0}
    a = sun_lamp(sun_vector(40.0, 0.0), 3.0, sky)
    b = sun_lamp(sun_vector(40.0, 0.0), 3.0, {**sky, "w_sun": [6e4, 5.6e4, 5e4]})
    assert b.strength == pytest.approx(2 * a.strength) and "Lalonde" in a.source
    assert a.colour[2] < a.colour[0] and 0.53 <= a.angle_deg <= 5.0
    assert math.isfinite(a.direct_to_diffuse)


def test_image_sky_irradiance_leaves_the_sun_out():
    from estimator.core.sky import luminance, preetham_relative_luminance, sky_irradiance

    p = LMParams(40.0, 90.0, 3.0, (3e2, 2.8e2, 2.5e2), (0.5, 0.6, 0.8), 30.0, 0.08)  # a wide, resolved lobe
    img = render_lm(512, p)
    sun = find_image_sun(img)
    s = sun_vector(40.0, 90.0)
    want = float(luminance(sky_irradiance(lambda d: preetham_relative_luminance(d, s, 3.0)[..., None]
                                          * np.asarray(p.w_sky), 48, 96)))
    from estimator.core.world import image_sky_irradiance

    got = image_sky_irradiance(img, sun)
    assert got == pytest.approx(want, rel=0.05)
    assert image_sky_irradiance(img) > 1.1 * got  # with the sun in, more light


def test_place_and_time_fix_the_elevation_and_give_the_scene_north():
    from estimator.core.world import place_sun

    p = place_sun(sun_vector(30.0, 100.0), 42.0, 160.0)  # estimate at scene azimuth 100, true azimuth 160
    el, az = elevation_azimuth(np.asarray(p.sun_world))
    assert el == pytest.approx(42.0) and az == pytest.approx(100.0)
    assert p.north_deg == pytest.approx(300.0) and p.elevation_difference_deg == pytest.approx(-12.0)
    # turning the scene by its north makes the sun's true azimuth come out
    assert (az - p.north_deg) % 360 == pytest.approx(160.0)


def test_ffmpeg_place_and_time_tags_are_read():
    from estimator.core.video import parse_ffmpeg_metadata

    text = """Input #0, mov,mp4,m4a,3gp,3g2,mj2, from 'IMG_0001.MOV':
  Metadata:
    major_brand     : qt
    creation_time   : 2024-06-21T09:30:12.000000Z
    com.apple.quicktime.location.ISO6709: +48.8584+002.2945+035.000/
    location        : +48.8584+002.2945/
    location-eng    : +48.8584+002.2945/
"""
    m = parse_ffmpeg_metadata(text)
    assert m == {"creation_time": "2024-06-21T09:30:12.000000+00:00", "latitude": 48.8584, "longitude": 2.2945}
    assert parse_ffmpeg_metadata("Input #0, png_pipe") == {}
