import subprocess
import sys

import numpy as np
import pytest

from estimator.core import sky
from estimator.core.errors import InputError
from estimator.core.geometry import angular_error_deg, sun_vector
from estimator.exr import read_exr


def test_appendix_a_tables_verbatim():
    assert sky.PEREZ_Y[0].tolist() == [0.1787, -1.4630]
    assert sky.PEREZ_y[3].tolist() == [-0.0441, -1.6537]
    assert sky.ZENITH_x[2].tolist() == [0.1169, -0.2120, 0.0605, 0.2589]


def test_zenith_luminance_eq_a3():
    T, ts = 3.0, np.radians(40)
    chi = (4 / 9 - T / 120) * (np.pi - 2 * ts)
    expected = (4.0453 * T - 4.9710) * np.tan(chi) - 0.2155 * T + 2.4192
    assert sky.zenith_xyY(T, ts)[2] == pytest.approx(expected)


def test_preetham_zenith_equals_zenith_values_and_is_bluish():
    s = sun_vector(40, 100)
    xz, yz, Yz = sky.zenith_xyY(3.0, np.radians(50))
    rgb = sky.preetham_radiance(np.array([0.0, 0.0, 1.0]), s, 3.0)
    assert sky.luminance(rgb) == pytest.approx(Yz, rel=2e-3)  # Y is luminance, up to matrix rounding
    assert rgb[2] > rgb[0]  # clear sky zenith is blue
    assert sky.preetham_relative_luminance(np.array([0.0, 0.0, 1.0]), s, 3.0) == pytest.approx(1.0)


def test_preetham_brightest_towards_sun():
    s = sun_vector(35, 210)
    img = sky.render_preetham(256, s, 3.0)
    dirs = sky.equirect_directions(256)
    i = np.argmax(sky.luminance(img))
    assert angular_error_deg(dirs.reshape(-1, 3)[i], s) < 1.5


def test_lm_sun_lobe_peaks_at_sun_and_decays():
    g = np.radians([0.05, 0.5, 5, 45, 120])
    f = sky.lm_sun(g, beta=100, kappa=0.025)
    assert f[0] > 0.99 and np.all(np.diff(f) <= 0) and f[-1] < 1e-6


def test_lm_params_and_evaluator():
    p = sky.LMParams(sun_elevation_deg=20, sun_azimuth_deg=300, turbidity=4)
    assert p.vector().shape == (11,)
    dirs = sky.equirect_directions(128)
    rad = sky.lm_radiance(dirs, p)
    assert rad.shape == (64, 128, 3) and np.all(np.isfinite(rad)) and np.all(rad >= 0)
    i = np.argmax(sky.luminance(rad))
    assert angular_error_deg(dirs.reshape(-1, 3)[i], p.sun_dir) < 2.0
    # far from the sun only the sky term is left
    far = -p.sun_dir * np.array([1, 1, -1])
    far = far / np.linalg.norm(far)
    assert np.allclose(sky.lm_radiance(far, p), np.asarray(p.w_sky) *
                       sky.preetham_relative_luminance(far, p.sun_dir, 4), rtol=1e-6)


@pytest.mark.parametrize("kw", [dict(turbidity=12), dict(beta=-1), dict(kappa=0), dict(w_sun=(1, 2))])
def test_lm_bad_params(kw):
    with pytest.raises(InputError):
        sky.LMParams(**kw)


def test_equirect_mapping_matches_blender_environment_default():
    # east at the centre column, north a quarter across, zenith on the top row
    W = 400
    assert sky.direction_to_equirect_pixel([1, 0, 0], W) == pytest.approx((200, 100))
    assert sky.direction_to_equirect_pixel([0, 1, 0], W)[0] == pytest.approx(100)
    dirs = sky.equirect_directions(W)
    c, r = sky.direction_to_equirect_pixel(dirs[37, 211], W)
    assert (c, r) == pytest.approx((211.5, 37.5))


def test_bad_width():
    with pytest.raises(InputError, match="--width"):
        sky.equirect_directions(101)


def test_sky_cli_writes_exr(tmp_path):
    out = tmp_path / "lm.exr"
    subprocess.run([sys.executable, "-m", "estimator.cli", "sky", "--model", "lm", "--sun-elevation", "25",
                    "--sun-azimuth", "80", "--turbidity", "3", "--width", "64", "--out", str(out)], check=True)
    img = read_exr(out)
    assert img.shape == (32, 64, 3) and img.dtype == np.float32
    bad = subprocess.run([sys.executable, "-m", "estimator.cli", "sky", "--model", "preetham", "--sun-elevation",
                          "25", "--sun-azimuth", "80", "--turbidity", "0.5", "--width", "64", "--out",
                          str(tmp_path / "x.exr")], capture_output=True, text=True)
    assert bad.returncode == 2 and "--turbidity" in bad.stderr
    assert not (tmp_path / "x.exr").exists()
