import numpy as np
import pytest

from estimator.core.errors import InputError
from estimator.core.posenc import cyclic_encoding, stacked_encoding
from estimator.stats import cumulative_curve, error_stats, plot_cumulative


def test_cyclic_encoding_periodic_across_359_to_0():
    d, alpha = 64, 4.0
    e = cyclic_encoding(np.radians([358.0, 359.0, 0.0, 1.0, 360.0]), d, alpha)
    step_wrap = np.linalg.norm(e[1] - e[2])
    step_inside = np.linalg.norm(e[2] - e[3])
    assert step_wrap == pytest.approx(step_inside, rel=1e-6)
    assert np.allclose(e[2], e[4])


def test_cyclic_encoding_unique():
    d, alpha = 64, 4.0
    e = cyclic_encoding(np.radians(np.arange(0, 360, 0.5)), d, alpha)
    dist = np.linalg.norm(e[:, None] - e[None], axis=-1)
    np.fill_diagonal(dist, np.inf)
    assert dist.min() > 1e-3
    # a single sine (no interlacing) would not be unique: sin(sin(phi)) repeats for phi and pi - phi
    assert np.allclose(e[20, 0::2], e[340, 0::2])  # 10 deg and 170 deg share the sine half
    assert not np.allclose(e[20], e[340])


def test_stacked_encoding_width():
    pe = stacked_encoding(np.zeros(5), np.zeros(5), np.zeros(5), 512)
    assert pe.shape == (5, 512)
    with pytest.raises(InputError):
        cyclic_encoding(0.0, 7)


def test_error_stats_and_curve(tmp_path):
    s = error_stats([1, 2, 3, 10])
    assert (s.median, s.mean, s.min, s.max, s.count) == (2.5, 4.0, 1.0, 10.0, 4)
    assert s.std == pytest.approx(np.std([1, 2, 3, 10]))
    thr, frac = cumulative_curve([1, 2, 3, 10], max_deg=10, steps=11)
    assert frac[0] == 0 and frac[2] == 0.5 and frac[-1] == 1.0
    png = plot_cumulative({"a": np.array([1, 5, 9.0])}, tmp_path / "c.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(InputError):
        error_stats([])
