"""Spatial and temporal aggregation of noisy sun estimates (Sec. 4.2.1): scikit-learn's IsolationForest
(contamination 0.5) removes outliers, then MeanShift on the inliers, with the bandwidth set to the median
pairwise distance, climbs to the densest mode. The result is renormalised to a unit vector.

The forest cuts along coordinate axes, and scikit-learn's mean shift breaks ties between equally dense modes by
their coordinates, so on their own both depend on how the world axes are named: the add-on's world (the scene
camera) and the CLI's (the first frame's camera) differ by a rotation, and with a widely spread network the two
kept different frames of one static plate (27 deg apart). Both therefore run in a frame fixed by the estimates
themselves (:func:`canonical_frame`), which makes the aggregation rotation-equivariant.

The ablation of Fig. 4.11 (single, mean all, mean inliers, mean shift) uses the same functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .geometry import angular_error_deg, as_unit

CONTAMINATION = 0.5
# The reference does not give a forest size; 50 trees isolate the same points as sklearn's default 100 on our
# crop sets (32 points in 3D) at half the cost (the fits dominate aggregation time).
N_TREES = 50


@dataclass(frozen=True)
class Aggregate:
    direction: np.ndarray  # unit vector
    inliers: np.ndarray  # bool mask over the inputs
    spread_deg: float  # mean angular distance of all inputs from the result
    mean_all: np.ndarray
    mean_inliers: np.ndarray


def _unit_rows(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _mean_dir(v: np.ndarray) -> np.ndarray:
    m = v.mean(axis=0)
    return m / np.linalg.norm(m) if np.linalg.norm(m) > 1e-9 else v[0]


def canonical_frame(v: np.ndarray) -> np.ndarray:
    """Rotation Q (rows x, y, z) fixed by the points alone, so that ``canonical_frame(v @ R.T) = Q @ R.T``:
    z along their mean, x along their widest spread across z (signed so the spread's third moment is
    positive), y = z x x. Only ties (points symmetric about z) leave it undetermined."""
    m = v.mean(axis=0)
    if np.linalg.norm(m) < 1e-9:  # no mean direction: the axis of greatest second moment instead
        w, e = np.linalg.eigh(v.T @ v)
        m = e[:, -1] * (1.0 if np.sum((v @ e[:, -1]) ** 3) >= 0 else -1.0)
    z = m / np.linalg.norm(m)
    across = v - np.outer(v @ z, z)
    w, e = np.linalg.eigh(across.T @ across)
    x = e[:, -1] - (e[:, -1] @ z) * z
    if np.linalg.norm(x) < 1e-9:  # all points on the z axis: any x will do
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    if np.sum((across @ x) ** 3) < 0:
        x = -x
    return np.stack([x, np.cross(z, x), z])


def inlier_mask(v: np.ndarray, seed: int = 0, contamination: float = CONTAMINATION) -> np.ndarray:
    from sklearn.ensemble import IsolationForest

    if len(v) < 4:
        return np.ones(len(v), dtype=bool)
    forest = IsolationForest(contamination=contamination, random_state=seed, n_estimators=N_TREES)
    return forest.fit_predict(v) == 1


def mean_shift_mode(v: np.ndarray) -> np.ndarray:
    from sklearn.cluster import MeanShift

    if len(v) < 3:
        return _mean_dir(v)
    from scipy.spatial.distance import pdist  # here, not at import: scipy.spatial costs 0.2 s of start-up

    bw = float(np.median(pdist(v)))
    if bw < 1e-6:
        return _mean_dir(v)
    ms = MeanShift(bandwidth=bw, bin_seeding=False).fit(v)
    labels, counts = np.unique(ms.labels_, return_counts=True)
    centre = ms.cluster_centers_[labels[np.argmax(counts)]]
    return centre / max(np.linalg.norm(centre), 1e-12)


def aggregate(vectors, seed: int = 0, contamination: float = CONTAMINATION) -> Aggregate:
    """Robust mode of direction estimates (N, 3), any length (normalised first)."""
    v = np.asarray(vectors, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise InputError(f"aggregate: expected (N, 3) estimates, got shape {v.shape}")
    v = _unit_rows(as_unit(v, "estimates"))
    Q = canonical_frame(v)  # forest and mean shift see the same points whatever the world frame
    vc = v @ Q.T
    mask = inlier_mask(vc, seed, contamination)
    mode = Q.T @ mean_shift_mode(vc[mask])
    spread = float(np.mean(angular_error_deg(v, mode[None])))
    return Aggregate(mode, mask, spread, _mean_dir(v), _mean_dir(v[mask]))
