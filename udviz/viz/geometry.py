"""Rotations and poses as quaternions ``(w, x, y, z)``, and paths drawn as line segments.

All functions broadcast over leading axes, so a whole run's poses are computed at once.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["compose", "quat_from_axis_angle", "quat_from_euler_zyx", "quat_mul", "rotate",
           "segments", "thin"]


def quat_from_axis_angle(axis: Sequence[float], angle: np.ndarray | float) -> np.ndarray:
    """Unit quaternions ``(w, x, y, z)`` of rotations by ``angle`` about ``axis``.

    Parameters
    ----------
    axis : sequence of 3 floats
        The rotation axis (any length but zero).
    angle : float or numpy.ndarray
        Angles, rad.

    Returns
    -------
    numpy.ndarray, shape ``angle.shape + (4,)``
    """
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    half = np.asarray(angle, dtype=float)[..., None] / 2
    return np.concatenate([np.cos(half), np.sin(half) * a], axis=-1)


def quat_mul(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Hamilton product ``q r`` of quaternions ``(w, x, y, z)``.

    Parameters
    ----------
    q, r : numpy.ndarray, shape (..., 4)
        Broadcast over the leading axes.

    Returns
    -------
    numpy.ndarray, shape (..., 4)
    """
    w1, x1, y1, z1 = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    w2, x2, y2, z2 = np.moveaxis(np.asarray(r, dtype=float), -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The vector(s) ``v`` rotated by the unit quaternion(s) ``q``.

    Parameters
    ----------
    q : numpy.ndarray, shape (..., 4)
        Unit quaternions ``(w, x, y, z)``.
    v : numpy.ndarray, shape (..., 3)

    Returns
    -------
    numpy.ndarray, shape (..., 3)
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    u, w = q[..., 1:], q[..., :1]
    t = 2 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def quat_from_euler_zyx(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Quaternions of ``Rz(psi) Ry(theta) Rx(phi)``.

    Parameters
    ----------
    phi, theta, psi : float or numpy.ndarray
        Roll, pitch and yaw, rad (broadcast together).

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        ``(w, x, y, z)``.
    """
    return quat_mul(quat_mul(quat_from_axis_angle((0, 0, 1), psi),
                             quat_from_axis_angle((0, 1, 0), theta)),
                    quat_from_axis_angle((1, 0, 0), phi))


def compose(*poses: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """World pose of a chain of ``(position, wxyz)`` poses, each relative to the one before.

    ``compose(parent, child)`` is where viser draws a node named ``parent/child``.

    Parameters
    ----------
    *poses : tuple of (array_like, array_like)
        Positions (3,) and unit quaternions ``(w, x, y, z)``, outermost first.

    Returns
    -------
    position, wxyz : numpy.ndarray
    """
    pos, q = (np.asarray(a, dtype=float) for a in poses[0])
    for p, r in poses[1:]:
        pos = pos + rotate(q, np.asarray(p, dtype=float))
        q = quat_mul(q, r)
    return pos, q


def segments(points: np.ndarray) -> np.ndarray:
    """The line segments joining consecutive points of a path.

    Parameters
    ----------
    points : numpy.ndarray, shape (n, 3)

    Returns
    -------
    numpy.ndarray, shape (n - 1, 2, 3)
        Start and end of each segment (what ``add_line_segments`` takes).
    """
    return np.stack([points[:-1], points[1:]], axis=1)


def thin(points: np.ndarray, most: int = 400) -> np.ndarray:
    """At most about ``most`` points of a path, keeping its end (a smooth line all the same).

    Parameters
    ----------
    points : numpy.ndarray, shape (n, ...)
    most : int
        About how many points to keep: every k-th, k = max(1, n // most), and the last.

    Returns
    -------
    numpy.ndarray
    """
    step = max(1, len(points) // most)
    return np.concatenate([points[::step], points[-1:]])
