"""Spatial and temporal aggregation of noisy sun estimates (Sec. 4.2.1): scikit-learn's IsolationForest
(contamination 0.5) removes outliers, then MeanShift on the inliers, with the bandwidth set to the median
pairwise distance, climbs to the densest mode. The result is renormalised to a unit vector.

The ablation of Fig. 4.11 (single, mean all, mean inliers, mean shift) uses the same functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import pdist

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
    mask = inlier_mask(v, seed, contamination)
    mode = mean_shift_mode(v[mask])
    spread = float(np.mean(angular_error_deg(v, mode[None])))
    return Aggregate(mode, mask, spread, _mean_dir(v), _mean_dir(v[mask]))
