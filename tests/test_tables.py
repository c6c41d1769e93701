import csv

import numpy as np
import pytest
from scipy.stats import qmc

from udviz.design import core, max_factors, uniform_design
from udviz.design._kernels import level_kernels, table_cd2_squared
from udviz.design.tables import load_table, stored_sizes

LARGE_N = (101, 151, 201, 301, 401, 501, 601, 801, 1001)


def required_sizes():
    small = [(n, s) for n in range(2, 101) for s in range(1, 9) if s <= max_factors(n)]
    return small + [(n, s) for n in LARGE_N for s in range(1, 13)]


def test_every_required_size_is_stored():
    missing = sorted(set(required_sizes()) - set(stored_sizes()))
    assert not missing, f"stored tables missing for {missing[:10]}..."


def test_stored_tables_are_u_type_with_their_recorded_discrepancy():
    for (n, s), info in stored_sizes().items():
        table, _ = load_table(n, s)
        assert table.shape == (n, s)
        assert np.array_equal(np.sort(table, axis=0), np.tile(np.arange(1, n + 1)[:, None], s))
        f, C = level_kernels(n)
        value = table_cd2_squared(np.ascontiguousarray(table - 1), f, C)
        assert value == pytest.approx(info.cd2_squared, rel=1e-9, abs=1e-15), (n, s)


@pytest.mark.parametrize(("n", "s"), [(13, 4), (30, 3), (57, 8), (301, 6), (1001, 12)])
def test_stored_discrepancy_agrees_with_scipy(n, s):
    d = uniform_design(n, s)
    assert d.method == "stored"
    assert d.cd2_squared == pytest.approx(qmc.discrepancy(d.points, method="CD"),
                                          rel=1e-10, abs=1e-14)


@pytest.mark.parametrize(("n", "s"), [(7, 3), (16, 5), (29, 6), (64, 4), (97, 8), (151, 6)])
def test_stored_beats_both_lattices(n, s):
    stored = uniform_design(n, s).cd2_squared
    for method in ("glp", "glp-loo"):
        if s <= max_factors(n, method):
            assert stored <= uniform_design(n, s, method=method).cd2_squared + 1e-15


def test_auto_loads_without_optimising(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("auto must not optimise when a table is stored")

    monkeypatch.setattr(core, "optimize_table", fail)
    d = uniform_design(601, 6)
    assert d.method == "stored" and d.table.shape == (601, 6)


def test_close_to_best_known_designs(shared_reference):
    """Published best CD2 squared for n <= 30, s <= 6: within 2 % or below."""
    path = shared_reference / "ud_cd2_best_known.csv"
    rows = [r for r in csv.DictReader(path.open()) if int(r["n"]) <= 30 and int(r["s"]) <= 6]
    assert len(rows) > 100
    worse = []
    for r in rows:
        n, s, best = int(r["n"]), int(r["s"]), float(r["cd2_squared"])
        ours = uniform_design(n, s).cd2_squared
        if ours > best * 1.02:
            worse.append((n, s, ours / best - 1))
    assert not worse, f"more than 2 % above the best known: {worse}"
