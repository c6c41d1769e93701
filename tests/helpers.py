"""Module-level helpers for tests that ship work to other processes (they must pickle)."""

import time

import numpy as np


def slow_sphere(k):
    """A black-box cost that takes a little while per run."""
    time.sleep(0.002)
    return float(np.sum((np.asarray(k) - 0.25) ** 2))


def first_order_rhs(t, X, K):
    """dy/dt = -y + k (1 - y), vectorised over runs."""
    return -X + K[:, :1] * (1 - X)


def output_y(t, X):
    return X[:, 0]


def reference_one(t):
    return 1.0
