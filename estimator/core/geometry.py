"""Sun geometry in the project's frames (docs/formats.md).

World frame: Blender's, +Z up, +Y north, +X east. Camera frame: Blender's, +X right, +Y up, looking down -Z.
Sun direction: unit vector from the scene towards the sun. Elevation above the horizon, azimuth clockwise
from north (+Y) towards east (+X), both in degrees: ``v = (sin az cos el, cos az cos el, sin el)``.
A pose is ``R_world_from_camera`` (3x3) with ``v_world = R @ v_camera`` (Sec. 4.2.1, Calibration).
"""

from __future__ import annotations

import numpy as np

from .errors import InputError

# Largest |R R^T - I| entry accepted in a pose: a rotation written with 4 decimals is off by up to 1.8e-4 (each
# entry by 5e-5), well inside; a shear of 1e-3 is 0.06 deg. Accepted poses are snapped to the nearest rotation.
ROTATION_TOL = 1e-3


def as_unit(v, name: str = "vector") -> np.ndarray:
    """Return ``v`` (shape (..., 3)) scaled to unit length; refuse NaN, infinite or zero vectors."""
    v = np.asarray(v, dtype=np.float64)
    if v.shape[-1:] != (3,):
        raise InputError(f"{name}: expected 3 components, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name}: contains NaN or infinite values")
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise InputError(f"{name}: zero-length vector has no direction")
    return v / n


def sun_vector(elevation_deg, azimuth_deg) -> np.ndarray:
    """World-frame unit vector towards the sun from elevation and azimuth in degrees (broadcasts)."""
    el = np.radians(np.asarray(elevation_deg, dtype=np.float64))
    az = np.radians(np.asarray(azimuth_deg, dtype=np.float64))
    if not (np.all(np.isfinite(el)) and np.all(np.isfinite(az))):
        raise InputError("elevation/azimuth: NaN or infinite angle")
    if np.any(np.abs(el) > np.pi / 2 + 1e-12):
        raise InputError("elevation: must lie in [-90, 90] degrees")
    return np.stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)], axis=-1)


def elevation_azimuth(v) -> tuple[np.ndarray, np.ndarray]:
    """(elevation_deg, azimuth_deg) of world-frame direction(s); azimuth in [0, 360)."""
    u = as_unit(v, "sun direction")
    el = np.degrees(np.arcsin(np.clip(u[..., 2], -1.0, 1.0)))
    az = np.degrees(np.arctan2(u[..., 0], u[..., 1])) % 360.0
    return el, az


def angular_error_deg(a, b) -> np.ndarray:
    """Angle in degrees between direction(s) a and b: ``atan2(|a x b|, a.b)``, which, unlike the arccosine of
    the normalised dot product, resolves small angles (identical float32 vectors gave 1.2e-6 deg that way)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    na = np.linalg.norm(a, axis=-1)
    nb = np.linalg.norm(b, axis=-1)
    if np.any(na < 1e-12) or np.any(nb < 1e-12) or not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise InputError("angular error: NaN or zero-length direction")
    a, b = np.broadcast_arrays(a, b)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def rotation_x(deg: float) -> np.ndarray:
    t = np.radians(deg)
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)


def rotation_y(deg: float) -> np.ndarray:
    t = np.radians(deg)
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=np.float64)


def rotation_z(deg: float) -> np.ndarray:
    t = np.radians(deg)
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)


def check_rotation(R, name: str = "R_world_from_camera") -> np.ndarray:
    """Return R as a float array after checking it is a finite, orthonormal (within :data:`ROTATION_TOL`),
    right-handed 3x3 matrix; one within the tolerance comes back as the nearest exact rotation."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        raise InputError(f"{name}: expected a 3x3 matrix, got shape {R.shape}")
    if not np.all(np.isfinite(R)):
        raise InputError(f"{name}: contains NaN or infinite values")
    if float(np.abs(R).max()) > 1.0 + ROTATION_TOL:  # no rotation's entry is larger (and R R^T could overflow)
        raise InputError(f"{name}: not an orthonormal rotation: an entry is {float(np.abs(R).max()):.3g}, and a "
                         f"rotation's lie within [-1, 1]")
    dev = float(np.abs(R @ R.T - np.eye(3)).max())
    if dev > ROTATION_TOL:
        raise InputError(f"{name}: not an orthonormal rotation: the largest entry of |R R^T - I| is {dev:.2g}, above "
                         f"the tolerance {ROTATION_TOL:g} (entries rounded to 4 decimals are within it)")
    if np.linalg.det(R) < 0:
        raise InputError(f"{name}: not an orthonormal right-handed rotation: det(R) < 0 (a reflection)")
    if dev > 1e-12:  # rounded entries: the nearest rotation, so that R^T is its inverse downstream
        u, _, vt = np.linalg.svd(R)
        R = u @ vt
    return R


def camera_pose(yaw_deg: float, pitch_deg: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """``R_world_from_camera`` for a camera looking along heading ``yaw_deg`` (clockwise from north),
    tilted up by ``pitch_deg`` and rolled by ``roll_deg`` about its viewing axis.

    With all angles zero the camera looks north (+Y) with its up (+Y camera) along world +Z. Roll turns
    the camera about its own viewing axis, so it changes neither heading nor pitch.
    """
    return rotation_z(-yaw_deg) @ rotation_x(90.0 + pitch_deg) @ rotation_z(roll_deg)


def camera_yaw_deg(R_world_from_camera) -> float:
    """Heading of the camera's viewing direction (-Z camera) about world +Z, clockwise from north, degrees.

    Falls back to the camera's up axis when it looks straight up or down.
    """
    R = check_rotation(R_world_from_camera)
    fwd = -R[:, 2]
    if np.hypot(fwd[0], fwd[1]) < 1e-6:
        fwd = R[:, 1] * np.sign(-fwd[2])
    return float(np.degrees(np.arctan2(fwd[0], fwd[1])) % 360.0)


def camera_to_world(v_camera, R_world_from_camera) -> np.ndarray:
    """Move camera-frame direction(s) (..., 3) into the world frame: ``v_world = R @ v_camera``."""
    R = check_rotation(R_world_from_camera)
    return np.asarray(v_camera, dtype=np.float64) @ R.T


def world_to_camera(v_world, R_world_from_camera) -> np.ndarray:
    """Inverse of :func:`camera_to_world`: ``v_camera = R^T @ v_world``."""
    R = check_rotation(R_world_from_camera)
    return np.asarray(v_world, dtype=np.float64) @ R


def pixel_direction_camera(u, v, width: int, height: int, hfov_deg: float) -> np.ndarray:
    """Camera-frame unit ray through pixel centre coordinates (u right, v down, in pixels) of a pinhole
    camera with horizontal field of view ``hfov_deg``; row 0 is the top row."""
    f = 0.5 * width / np.tan(np.radians(hfov_deg) / 2)
    x = (np.asarray(u, dtype=np.float64) - width / 2) / f
    y = -(np.asarray(v, dtype=np.float64) - height / 2) / f
    d = np.stack([x, y, -np.ones_like(x)], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def vfov_deg(hfov_deg: float, width: int, height: int) -> float:
    """Vertical field of view of a pinhole camera with square pixels."""
    return float(np.degrees(2 * np.arctan(np.tan(np.radians(hfov_deg) / 2) * height / width)))


def rotation_between(a, b) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` onto unit vector ``b`` (Rodrigues)."""
    a, b = as_unit(a, "a"), as_unit(b, "b")
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-12:  # opposite: half a turn about any perpendicular axis
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + K + K @ K / (1 + c)


def rotation_angle_deg(R) -> float:
    """The angle of rotation matrix ``R`` in degrees (0 for the identity); of ``A.T @ B``, how far B is from A."""
    return float(np.degrees(np.arccos(np.clip((np.trace(np.asarray(R)) - 1) / 2, -1.0, 1.0))))


MAX_MEAN_TILT_DEG = 30.0  # a moving outdoor camera's mean up axis is rarely further than this from the vertical


def cameras_up(poses) -> np.ndarray:
    """The mean up axis (+Y camera) of the cameras, in their world frame."""
    ups = np.stack([check_rotation(R)[:, 1] for R in poses])
    return as_unit(ups.mean(axis=0), "mean camera up")


def level_from_cameras(poses, max_tilt_deg: float = MAX_MEAN_TILT_DEG):
    """(R_level_from_world or None, tilt_deg). Where the cameras' mean up axis leans more than ``max_tilt_deg``
    from world +Z, the world frame is not oriented (an unoriented camera solve: the first camera at the
    identity, no floor set), and the rotation that takes that mean up onto +Z is returned: the average camera
    is then taken to be level. ``tilt_deg`` is that lean."""
    up = cameras_up(poses)
    tilt = float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0))))
    if tilt <= max_tilt_deg:
        return None, tilt
    return rotation_between(up, np.array([0.0, 0.0, 1.0])), tilt
