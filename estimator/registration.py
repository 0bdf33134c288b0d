"""Camera rotations from the footage itself, for ``sunlit estimate`` without ``--poses``.

Neighbouring frames are matched with SIFT features (OpenCV) and Lowe's ratio test. For each pair, the
matches' bearing vectors (through the focal length that ``--hfov`` gives) are fitted by a rotation-only model:
RANSAC on the homography ``K R K^-1`` picks the inliers, and the rotation is the orthogonal Procrustes
(Kabsch) fit of the inlier bearings. Where the rotation-only model explains too few matches (a walk past near
objects), the essential matrix (``cv2.findEssentialMat`` / ``recoverPose``) gives the rotation instead. The
rotations are chained from the first frame, whose camera frame is the world, as without poses.

The camera *moved* when any pair's rotation or its features' median displacement exceeds a small threshold;
otherwise the footage is a static camera, as before. A pair that cannot be registered (a cut, too little
overlap, a featureless frame) is an :class:`~estimator.core.errors.InputError` that names the frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .core.errors import InputError
from .core.geometry import rotation_angle_deg

REGISTRATION_WIDTH = 640  # frames are matched at this width (the networks see far fewer pixels)
MIN_INLIERS = 10  # a rotation has 3 degrees of freedom; RANSAC's share of inliers guards against chance fits
MOVED_DEG = 0.5  # a pair rotated more than this: the camera moved
MOVED_PX_FRACTION = 0.004  # or its features moved more than this share of the width (a translation)
MIN_ESSENTIAL_INLIERS = 30  # five degrees of freedom and a looser model: more support asked for
MIN_ROTATION_SHARE = 0.3  # below this share of the matches the rotation-only fit fails: essential matrix, or refuse


class Featureless(InputError):
    """Frames with too few features to tell whether (or how) the camera moved."""


@dataclass
class Registration:
    poses: list[np.ndarray]  # R_world_from_camera, world = the first frame's camera frame
    moved: bool
    pairs: list[dict] = field(default_factory=list)  # per neighbouring pair: rotation, inliers, model

    def as_json(self) -> dict:
        return {"moved": self.moved, "pairs": self.pairs}


def _gray(frame: np.ndarray) -> np.ndarray:
    import cv2

    g = cv2.cvtColor(np.ascontiguousarray(frame[..., :3]), cv2.COLOR_RGB2GRAY)
    if g.shape[1] > REGISTRATION_WIDTH:
        h = round(g.shape[0] * REGISTRATION_WIDTH / g.shape[1])
        g = cv2.resize(g, (REGISTRATION_WIDTH, h), interpolation=cv2.INTER_AREA)
    return g


def _bearings(pts: np.ndarray, width: int, height: int, hfov_deg: float) -> np.ndarray:
    """Camera-frame unit rays (+X right, +Y up, looking down -Z) of pixel positions (N, 2)."""
    f = 0.5 * width / np.tan(np.radians(hfov_deg) / 2)
    d = np.stack([(pts[:, 0] - width / 2) / f, -(pts[:, 1] - height / 2) / f, -np.ones(len(pts))], axis=1)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation R minimising sum |b_i - R a_i|^2 (rows are vectors)."""
    U, _, Vt = np.linalg.svd(b.T @ a)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def _pair_rotation(kp1, des1, kp2, des2, size, hfov_deg, names) -> tuple[np.ndarray, dict]:
    """R_cam2_from_cam1 of a neighbouring pair and what the fit saw."""
    import cv2

    w, h = size
    if des1 is None or des2 is None or len(kp1) < MIN_INLIERS or len(kp2) < MIN_INLIERS:
        raise Featureless(f"frames {names[0]} and {names[1]} have too few features to register (sky only, blank "
                          f"or blurred)")
    matches = cv2.BFMatcher(cv2.NORM_L2).knnMatch(des1, des2, k=2)
    good = [m for m, *n in matches if n and m.distance < 0.75 * n[0].distance]
    if len(good) < MIN_INLIERS:
        raise InputError(f"frames {names[0]} and {names[1]} cannot be registered: {len(good)} features match (a "
                         f"cut or too little overlap); pass --poses or --assume-static, or give frames of one continuous shot")
    p1 = np.float32([kp1[m.queryIdx].pt for m in good])
    p2 = np.float32([kp2[m.trainIdx].pt for m in good])
    disp = float(np.median(np.linalg.norm(p2 - p1, axis=1)))
    f = 0.5 * w / np.tan(np.radians(hfov_deg) / 2)
    _, mask = cv2.findHomography(p1, p2, cv2.RANSAC, 0.004 * w + 1.0)
    inl = mask.ravel().astype(bool) if mask is not None else np.zeros(len(good), bool)
    model, n_h = "rotation", int(inl.sum())
    if n_h < max(MIN_INLIERS, MIN_ROTATION_SHARE * len(good)):
        # the rotation-only model leaves most matches out: near objects and a moving camera, or a cut. Only then
        # the essential matrix (with a short baseline it is the less stable of the two: 11 deg off where the
        # rotation-only fit was 1 deg off on a committed walk)
        K = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1]])
        E, emask = cv2.findEssentialMat(p1, p2, K, cv2.RANSAC, 0.999, 0.004 * w + 1.0)
        if E is not None and E.shape == (3, 3):
            n, R_cv, _, _ = cv2.recoverPose(E, p1, p2, K, mask=emask)
            if n >= MIN_ESSENTIAL_INLIERS:
                # OpenCV's camera looks down +Z with y down; ours looks down -Z with y up: flip y and z
                F = np.diag([1.0, -1.0, -1.0])
                R = F @ R_cv @ F
                return R, {"model": "essential", "inliers": int(n), "matches": len(good),
                           "rotation_deg": rotation_angle_deg(R), "median_shift_px": disp}
        raise InputError(f"frames {names[0]} and {names[1]} cannot be registered: only {n_h} of {len(good)} "
                         f"matches fit one camera motion (a cut, or moving objects fill the frame); pass --poses "
                         f"or --assume-static")
    a = _bearings(p1[inl].astype(np.float64), w, h, hfov_deg)
    b = _bearings(p2[inl].astype(np.float64), w, h, hfov_deg)
    R = kabsch(a, b)  # b ~ R a: R_cam2_from_cam1
    return R, {"model": model, "inliers": int(inl.sum()), "matches": len(good),
               "rotation_deg": rotation_angle_deg(R), "median_shift_px": disp}


def register_frames(frames: list[np.ndarray], hfovs: list[float], names: list[str], progress=None) -> Registration:
    """Rotations of ``frames`` (uint8 RGB, any size, one shot) from their features, chained from the first."""
    import cv2

    grays = [_gray(f) for f in frames]
    sift = cv2.SIFT_create(nfeatures=2000, contrastThreshold=0.02)  # lawns and skies: low contrast
    feats = [sift.detectAndCompute(g, None) for g in grays]
    poses = [np.eye(3)]
    pairs = []
    moved = False
    for i in range(1, len(frames)):
        size = (grays[i].shape[1], grays[i].shape[0])
        if (grays[i - 1].shape != grays[i].shape) or abs(hfovs[i] - hfovs[i - 1]) > 1e-6:
            raise InputError(f"frames {names[i - 1]} and {names[i]} differ in size or field of view; pass --poses")
        R21, info = _pair_rotation(*feats[i - 1], *feats[i], size, hfovs[i], (names[i - 1], names[i]))
        info["frames"] = [names[i - 1], names[i]]
        pairs.append(info)
        moved |= info["rotation_deg"] > MOVED_DEG or info["median_shift_px"] > MOVED_PX_FRACTION * size[0]
        poses.append(poses[-1] @ R21.T)  # R_world_from_cam2 = R_world_from_cam1 @ R_cam1_from_cam2
        if progress:
            progress(i, len(frames) - 1)
    return Registration(poses, moved, pairs)
