"""The few binary-image operations the cues need, in numpy: a 3 x 3 box mean, erosion and connected
components with 4-connectivity, and the region connected to the top rows.

They give what ``scipy.ndimage``'s ``uniform_filter(a, 3)``, ``binary_erosion(m)`` and ``label(m)`` give with
their defaults (tests/test_cues.py checks it, labels numbered alike), without importing ``scipy.ndimage``,
which costs half a second of every ``sunlit estimate``'s start-up for frames of 160 x 107 pixels.
"""

from __future__ import annotations

import numpy as np


def box_mean3(a: np.ndarray) -> np.ndarray:
    """The mean over each pixel's 3 x 3 neighbourhood, edges mirrored (``scipy.ndimage.uniform_filter(a, 3)``,
    whose ``reflect`` mode repeats the edge pixel). Separable: rows, then columns."""
    a = np.asarray(a, dtype=np.float64)
    p = np.pad(a, ((1, 1), (0, 0)), mode="symmetric")
    rows = (p[:-2] + p[1:-1] + p[2:]) / 3.0
    p = np.pad(rows, ((0, 0), (1, 1)), mode="symmetric")
    return (p[:, :-2] + p[:, 1:-1] + p[:, 2:]) / 3.0


def erode4(mask: np.ndarray) -> np.ndarray:
    """One erosion by the 4-neighbour cross, outside the image counting as background
    (``scipy.ndimage.binary_erosion(mask)``)."""
    m = np.asarray(mask, dtype=bool)
    p = np.pad(m, 1, constant_values=False)
    return m & p[:-2, 1:-1] & p[2:, 1:-1] & p[1:-1, :-2] & p[1:-1, 2:]


def _component_roots(mask: np.ndarray) -> np.ndarray:
    """Per pixel of ``mask``, the flat index of its 4-connected component's first pixel in raster order;
    ``mask.size`` on the background. Minimum propagation with pointer jumping (a few dozen passes)."""
    h, w = mask.shape
    bg = h * w
    lab = np.where(mask, np.arange(bg).reshape(h, w), bg)
    while True:
        m = lab.copy()
        np.minimum(m[1:], lab[:-1], out=m[1:])
        np.minimum(m[:-1], lab[1:], out=m[:-1])
        np.minimum(m[:, 1:], lab[:, :-1], out=m[:, 1:])
        np.minimum(m[:, :-1], lab[:, 1:], out=m[:, :-1])
        m = np.where(mask, m, bg)
        m = np.where(mask, np.append(m.ravel(), bg)[m], bg)  # jump to the label of the pixel named
        if np.array_equal(m, lab):
            return lab
        lab = m


def label4(mask: np.ndarray) -> tuple[np.ndarray, int]:
    """(labels, count): the 4-connected components of ``mask`` numbered 1, 2, ... in the raster order of
    their first pixel, 0 on the background (``scipy.ndimage.label(mask)``)."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return np.zeros(mask.shape, dtype=np.int32), 0
    roots = _component_roots(mask)
    first = np.unique(roots[mask])
    labels = np.zeros(mask.shape, dtype=np.int32)
    labels[mask] = np.searchsorted(first, roots[mask]) + 1
    return labels, int(len(first))


def connected_to_top(mask: np.ndarray, rows: int) -> np.ndarray:
    """The pixels of ``mask`` whose 4-connected component reaches one of the first ``rows`` rows."""
    mask = np.asarray(mask, dtype=bool)
    if not mask[:rows].any():
        return np.zeros_like(mask)
    roots = _component_roots(mask)
    top = np.unique(roots[:rows][mask[:rows]])
    return mask & np.isin(roots, top)
