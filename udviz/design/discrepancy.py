"""Centred, wrap-around and mixture L2 discrepancies of point sets in [0, 1]^s.

The paper's CD2 (its equation 4) is a *square root*; published uniform-design tables and
:func:`scipy.stats.qmc.discrepancy` report its *square*. Both are offered here under names
that say which is which: :func:`cd2` and :func:`cd2_squared` (likewise for WD2 and MD2).

All kernels are O(n^2 s) in time and O(1) in extra memory (compiled with numba), so they
work for n in the thousands without building n x n x s arrays.

References
----------
.. [1] F. J. Hickernell, "A generalized discrepancy and quadrature error bound",
   Math. Comp. 67 (1998), 299-322.
.. [2] Y. Zhou, K.-T. Fang, J. Ning, "Mixture discrepancy for quasi-random point sets",
   J. Complexity 29 (2013), 283-301.
.. [3] K.-T. Fang, M.-Q. Liu, H. Qin, Y.-D. Zhou, *Theory and Application of Uniform
   Experimental Designs*, Springer 2018.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from udviz._validation import check_points

__all__ = ["cd2", "cd2_squared", "md2", "md2_squared", "wd2", "wd2_squared"]


@njit(cache=True)
def _cd2_squared(x: np.ndarray) -> float:  # pragma: no cover - compiled
    n, s = x.shape
    single = 0.0
    for i in range(n):
        p = 1.0
        for k in range(s):
            z = abs(x[i, k] - 0.5)
            p *= 1.0 + 0.5 * z - 0.5 * z * z
        single += p
    pair = 0.0
    for i in range(n):
        for j in range(i + 1, n):
            p = 1.0
            for k in range(s):
                p *= (1.0 + 0.5 * abs(x[i, k] - 0.5) + 0.5 * abs(x[j, k] - 0.5)
                      - 0.5 * abs(x[i, k] - x[j, k]))
            pair += p
    diag = 0.0
    for i in range(n):
        p = 1.0
        for k in range(s):
            p *= 1.0 + abs(x[i, k] - 0.5)
        diag += p
    return (13.0 / 12.0) ** s - 2.0 / n * single + (2.0 * pair + diag) / (n * n)


@njit(cache=True)
def _wd2_squared(x: np.ndarray) -> float:  # pragma: no cover - compiled
    n, s = x.shape
    pair = 0.0
    for i in range(n):
        for j in range(i + 1, n):
            p = 1.0
            for k in range(s):
                d = abs(x[i, k] - x[j, k])
                p *= 1.5 - d * (1.0 - d)
            pair += p
    diag = 1.5**s * n
    return -((4.0 / 3.0) ** s) + (2.0 * pair + diag) / (n * n)


@njit(cache=True)
def _md2_squared(x: np.ndarray) -> float:  # pragma: no cover - compiled
    n, s = x.shape
    single = 0.0
    for i in range(n):
        p = 1.0
        for k in range(s):
            z = abs(x[i, k] - 0.5)
            p *= 5.0 / 3.0 - 0.25 * z - 0.25 * z * z
        single += p
    total = 0.0
    for i in range(n):
        for j in range(i, n):
            p = 1.0
            for k in range(s):
                d = abs(x[i, k] - x[j, k])
                p *= (15.0 / 8.0 - 0.25 * abs(x[i, k] - 0.5) - 0.25 * abs(x[j, k] - 0.5)
                      - 0.75 * d + 0.5 * d * d)
            total += p if i == j else 2.0 * p
    return (19.0 / 12.0) ** s - 2.0 / n * single + total / (n * n)


def cd2_squared(points: np.ndarray) -> float:
    """Squared centred L2 discrepancy of points in [0, 1]^s.

    Parameters
    ----------
    points : array_like, shape (n, s)
        The points, one per row.

    Returns
    -------
    float
        CD2 squared; the same quantity as
        ``scipy.stats.qmc.discrepancy(points, method="CD")``.

    Examples
    --------
    >>> import numpy as np
    >>> round(cd2_squared(np.array([[0.25, 0.75], [0.75, 0.25]])), 6)
    0.046441
    """
    return float(_cd2_squared(check_points("points", points)))


def cd2(points: np.ndarray) -> float:
    """Centred L2 discrepancy CD2 as in the paper's equation 4 (the square root).

    Parameters
    ----------
    points : array_like, shape (n, s)
        The points, one per row, in [0, 1]^s.

    Returns
    -------
    float
        ``sqrt(cd2_squared(points))``.
    """
    return math.sqrt(max(cd2_squared(points), 0.0))


def wd2_squared(points: np.ndarray) -> float:
    """Squared wrap-around L2 discrepancy (scipy's ``method="WD"``).

    Parameters
    ----------
    points : array_like, shape (n, s)
        The points, one per row, in [0, 1]^s.

    Returns
    -------
    float
        WD2 squared.
    """
    return float(_wd2_squared(check_points("points", points)))


def wd2(points: np.ndarray) -> float:
    """Wrap-around L2 discrepancy, the square root of :func:`wd2_squared`.

    Parameters
    ----------
    points : array_like, shape (n, s)
        The points, one per row, in [0, 1]^s.

    Returns
    -------
    float
        WD2.
    """
    return math.sqrt(max(wd2_squared(points), 0.0))


def md2_squared(points: np.ndarray) -> float:
    """Squared mixture L2 discrepancy (scipy's ``method="MD"``).

    Parameters
    ----------
    points : array_like, shape (n, s)
        The points, one per row, in [0, 1]^s.

    Returns
    -------
    float
        MD2 squared.
    """
    return float(_md2_squared(check_points("points", points)))


def md2(points: np.ndarray) -> float:
    """Mixture L2 discrepancy, the square root of :func:`md2_squared`.

    Parameters
    ----------
    points : array_like, shape (n, s)
        The points, one per row, in [0, 1]^s.

    Returns
    -------
    float
        MD2.
    """
    return math.sqrt(max(md2_squared(points), 0.0))
