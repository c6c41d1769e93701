import math

import numpy as np
import pytest
from scipy.stats import qmc

from udviz.design import cd2, cd2_squared, md2, md2_squared, wd2, wd2_squared

PAIRS = [(cd2_squared, "CD"), (wd2_squared, "WD"), (md2_squared, "MD")]


@pytest.mark.parametrize(("func", "method"), PAIRS)
@pytest.mark.parametrize(("n", "s"), [(1, 1), (2, 3), (17, 1), (50, 4), (123, 7)])
def test_matches_scipy(func, method, n, s):
    x = np.random.default_rng(n * 100 + s).random((n, s))
    assert func(x) == pytest.approx(qmc.discrepancy(x, method=method), abs=1e-12, rel=1e-12)


def test_cd2_closed_form_single_point():
    # One point at the centre of [0,1]: CD2^2 = (13/12)^s - 2 + 1 from Hickernell's formula.
    for s in (1, 2, 5):
        x = np.full((1, s), 0.5)
        assert cd2_squared(x) == pytest.approx((13 / 12) ** s - 1.0, abs=1e-15)


def test_cd2_is_the_square_root():
    x = np.random.default_rng(3).random((20, 3))
    assert cd2(x) == pytest.approx(math.sqrt(cd2_squared(x)), rel=1e-15)
    assert wd2(x) == pytest.approx(math.sqrt(wd2_squared(x)), rel=1e-15)
    assert md2(x) == pytest.approx(math.sqrt(md2_squared(x)), rel=1e-15)


def test_paper_equation_4_form():
    # Equation 4 written with 2^(1-s) (2 + |z| - z^2) equals the Hickernell form.
    x = np.random.default_rng(5).random((9, 3))
    n, s = x.shape
    z = x - 0.5
    term1 = 2.0 ** (1 - s) / n * np.prod(2 + np.abs(z) - z**2, axis=1).sum()
    pair = np.prod(1 + 0.5 * np.abs(z)[:, None, :] + 0.5 * np.abs(z)[None, :, :]
                   - 0.5 * np.abs(x[:, None, :] - x[None, :, :]), axis=2).sum() / n**2
    assert cd2(x) == pytest.approx(math.sqrt((13 / 12) ** s - term1 + pair), rel=1e-13)


@pytest.mark.parametrize("bad", [np.array([[0.5, np.nan]]), np.array([[1.2, 0.1]]),
                                 np.array([0.1, 0.2]), np.zeros((0, 2)), [["a", "b"]]])
def test_bad_points(bad):
    with pytest.raises(ValueError, match="points"):
        cd2_squared(bad)
