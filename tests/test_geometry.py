import numpy as np
import pytest

from estimator.core import geometry as g
from estimator.core.errors import InputError


def test_sun_vector_contract_formula_and_inverse():
    v = g.sun_vector(30.0, 120.0)
    el, az = np.radians(30), np.radians(120)
    assert np.allclose(v, [np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
    e, a = g.elevation_azimuth(v)
    assert e == pytest.approx(30.0) and a == pytest.approx(120.0)
    # north, east, zenith
    assert np.allclose(g.sun_vector(0, 0), [0, 1, 0])
    assert np.allclose(g.sun_vector(0, 90), [1, 0, 0], atol=1e-12)
    assert np.allclose(g.sun_vector(90, 17), [0, 0, 1], atol=1e-12)


def test_elevation_azimuth_vectorised_roundtrip():
    rng = np.random.default_rng(0)
    el = rng.uniform(-89, 89, 100)
    az = rng.uniform(0, 360, 100)
    e, a = g.elevation_azimuth(g.sun_vector(el, az))
    assert np.allclose(e, el) and np.allclose(a, az)


def test_angular_error():
    assert g.angular_error_deg([1, 0, 0], [0, 2, 0]) == pytest.approx(90.0)
    assert g.angular_error_deg([1, 0, 0], [1, 0, 0]) == pytest.approx(0.0)
    assert g.angular_error_deg([1, 0, 0], [-3, 0, 0]) == pytest.approx(180.0)
    with pytest.raises(InputError):
        g.angular_error_deg([0, 0, 0], [1, 0, 0])
    with pytest.raises(InputError):
        g.angular_error_deg([np.nan, 0, 0], [1, 0, 0])


def test_bad_vectors_rejected():
    for bad in ([0, 0, 0], [np.nan, 1, 0], [1, 2]):
        with pytest.raises(InputError):
            g.as_unit(bad)


def test_camera_pose_and_yaw():
    R = g.camera_pose(0.0)
    # contract example: looking north, up = world +Z
    assert np.allclose(R, [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)
    for yaw in (0, 37, 90, 181, 359):
        R = g.camera_pose(yaw, pitch_deg=7, roll_deg=3)
        g.check_rotation(R)
        assert (g.camera_yaw_deg(R) - yaw + 180) % 360 - 180 == pytest.approx(0, abs=1e-9)
    # looking east: camera forward (-Z camera) is world +X
    assert np.allclose(g.camera_to_world([0, 0, -1], g.camera_pose(90)), [1, 0, 0], atol=1e-12)


def test_camera_world_roundtrip():
    R = g.camera_pose(123, 5, -4)
    v = g.as_unit([0.3, 0.5, -0.2])
    assert np.allclose(g.world_to_camera(g.camera_to_world(v, R), R), v)
    # batched
    vs = np.random.default_rng(1).normal(size=(10, 3))
    assert np.allclose(g.camera_to_world(vs, R), (R @ vs.T).T)


def test_check_rotation_rejects():
    with pytest.raises(InputError, match="orthonormal"):
        g.check_rotation(np.eye(3) * 2)
    with pytest.raises(InputError, match="NaN"):
        g.check_rotation(np.full((3, 3), np.nan))
    with pytest.raises(InputError, match="orthonormal"):
        g.check_rotation(np.diag([1, 1, -1]))
    huge = np.eye(3)
    huge[0, 0] = 1e308  # R R^T once overflowed, with numpy's warning on stderr before the refusal
    with np.errstate(over="raise"), pytest.raises(InputError, match="orthonormal.*1e\\+308"):
        g.check_rotation(huge)


def test_pixel_direction():
    d = g.pixel_direction_camera(50, 25, 100, 50, 90)
    assert np.allclose(d, [0, 0, -1])
    # right edge centre is 45 deg to the right for a 90 deg FOV
    d = g.pixel_direction_camera(100, 25, 100, 50, 90)
    assert g.angular_error_deg(d, [0, 0, -1]) == pytest.approx(45)
    assert d[0] > 0
    # top row is +Y
    assert g.pixel_direction_camera(50, 0, 100, 50, 90)[1] > 0


def test_rotation_angle_is_the_angle_turned_about_any_axis():
    assert g.rotation_angle_deg(np.eye(3)) == pytest.approx(0.0, abs=1e-6)
    for R, deg in ((g.rotation_z(37.0), 37.0), (g.rotation_x(-120.0), 120.0), (g.rotation_y(180.0), 180.0)):
        assert g.rotation_angle_deg(R) == pytest.approx(deg, abs=1e-4)
    A, B = g.camera_pose(10.0, 5.0), g.camera_pose(10.0, 25.0)
    assert g.rotation_angle_deg(A.T @ B) == pytest.approx(20.0, abs=1e-4)  # how far B is from A
