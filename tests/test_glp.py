import math
from itertools import combinations

import numpy as np
import pytest
from scipy.stats import qmc

from udviz.design import admissible_generators, glp_table, uniform_design


def recursion_table(n, h):
    """Equations 2-3 of the paper: u_1j = h_j, u_{i+1,j} = u_ij + h_j (minus n past n)."""
    T = np.zeros((n, len(h)), dtype=int)
    T[0] = h
    for i in range(1, n):
        nxt = T[i - 1] + np.asarray(h)
        T[i] = np.where(nxt > n, nxt - n, nxt)
    return T


def scipy_cd2sq(table):
    n = table.shape[0]
    return qmc.discrepancy((2 * table - 1) / (2 * n), method="CD")


@pytest.mark.parametrize(("n", "h"), [(7, [1, 2, 3]), (13, [1, 5, 3, 4]), (30, [1, 7, 11])])
def test_glp_table_is_the_papers_recursion(n, h):
    T = glp_table(n, h)
    np.testing.assert_array_equal(T, recursion_table(n, h))
    for col in T.T:
        assert sorted(col) == list(range(1, n + 1))


def test_admissible_generators_are_units():
    assert admissible_generators(12).tolist() == [1, 5, 7, 11]
    assert len(admissible_generators(301)) == 252  # phi(301) = phi(7) phi(43), as the notes say


def test_bad_generator_is_refused():
    with pytest.raises(ValueError, match="coprime to 12"):
        glp_table(12, [1, 4])


@pytest.mark.parametrize(("n", "s"), [(7, 3), (11, 4), (12, 2), (14, 3)])
def test_glp_is_best_over_every_subset(n, s):
    # Brute force over all subsets, h_1 = 1 not assumed: checks the row-permutation argument.
    best = min(scipy_cd2sq(glp_table(n, list(c)))
               for c in combinations(admissible_generators(n).tolist(), s))
    d = uniform_design(n, s, method="glp")
    assert d.cd2_squared == pytest.approx(best, rel=1e-12)
    assert d.cd2_squared == pytest.approx(scipy_cd2sq(d.table), rel=1e-12)
    np.testing.assert_array_equal(d.table, glp_table(n, d.generator))


def test_large_n_uses_power_generator():
    n, s = 301, 6
    d = uniform_design(n, s, method="glp")
    assert d.details["search"] == "power"
    h = d.generator
    a = int(h[1])
    assert h.tolist() == [pow(a, k, n) for k in range(s)]
    # The best over power generators: check a few others are not better.
    for b in (2, 3, 5, 10, 17):
        g = [pow(b, k, n) for k in range(s)]
        if math.gcd(b, n) == 1 and len(set(g)) == s:
            assert d.cd2_squared <= scipy_cd2sq(glp_table(n, g)) + 1e-15


def test_leave_one_out_drops_the_corner_row():
    n, s = 12, 3
    d = uniform_design(n, s, method="glp-loo")
    full = glp_table(n + 1, d.generator)
    assert full[-1].tolist() == [n + 1] * s
    np.testing.assert_array_equal(d.table, full[:-1])
    best = min(scipy_cd2sq(glp_table(n + 1, list(c))[:-1])
               for c in combinations(admissible_generators(n + 1).tolist(), s))
    assert d.cd2_squared == pytest.approx(best, rel=1e-12)
    # For even n the plain lattice is poor (phi(12) = 4 columns); LOO is better here.
    assert d.cd2_squared < uniform_design(n, s, method="glp").cd2_squared


@pytest.mark.parametrize(("n", "h", "match"), [
    (7, [1, 2.9], "h must be a non-empty 1-D sequence of integers"),
    (7, [[1, 2]], "h must be a non-empty 1-D sequence of integers"),
    (0, [1], "n must be >= 2, got 0"),
    (7.5, [1], "n must be an integer"),
    (12, [0], r"h must hold integers in 1..11 coprime to 12, got \[0\]"),
])
def test_glp_table_bad_input(n, h, match):
    with pytest.raises(ValueError, match=match):
        glp_table(n, h)
    with pytest.raises(ValueError, match="n must be"):
        admissible_generators(1)
