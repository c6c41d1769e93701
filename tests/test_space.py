import numpy as np
import pytest

from udviz import Factor, ParameterSpace, uniform_design


def paper_space():
    return ParameterSpace.from_ranges({
        "k_ele_p": (0, 60), "k_ele_d": (0, 60), "k_ele_i": (0, 30),
        "k_pit_p": (0, 60), "k_pit_d": (0, 60), "k_pit_i": (0, 6),
    })


def test_levels_follow_step_1():
    f = Factor("kp", 0.0, 60.0, "V/rad")
    assert f.step(301) == pytest.approx(0.2)
    lv = f.levels(301)
    assert lv[0] == 0.0 and lv[-1] == 60.0 and len(lv) == 301
    np.testing.assert_allclose(lv, 0.0 + 0.2 * np.arange(301), atol=1e-12)


def test_steps_and_n_from_steps():
    space = paper_space()
    np.testing.assert_allclose(space.steps(601), [0.1, 0.1, 0.05, 0.1, 0.1, 0.01])
    assert space.n_from_steps([0.2, 0.2, 0.1, 0.2, 0.2, 0.02]) == 301
    assert space.n_from_steps({"k_ele_p": 0.1, "k_ele_d": 0.1, "k_ele_i": 0.05,
                               "k_pit_p": 0.1, "k_pit_d": 0.1, "k_pit_i": 0.01}) == 601
    with pytest.raises(ValueError, match="different numbers of levels"):
        space.n_from_steps([0.2, 0.2, 0.2, 0.2, 0.2, 0.02])
    with pytest.raises(ValueError, match="whole number of intervals"):
        space.n_from_steps([0.7, 0.2, 0.1, 0.2, 0.2, 0.02])
    with pytest.raises(ValueError, match="must be > 0"):
        space.n_from_steps([0.0, 0.2, 0.1, 0.2, 0.2, 0.02])
    with pytest.raises(ValueError, match="one entry per factor"):
        space.n_from_steps([0.2])


def test_paper_gains_lie_on_the_level_grid():
    # Table 3, case 1 (n = 301) and case 2 (n = 601), with the corrected integral ranges.
    space = paper_space()
    for n, gains in [(301, [55.8, 37.8, 22.5, 38.8, 14.4, 0.0]),
                     (601, [58.1, 43.5, 18.35, 48.9, 15.3, 0.13])]:
        j = (np.array(gains) - space.lows) / space.steps(n)
        np.testing.assert_allclose(j, np.round(j), atol=1e-9)


def test_candidates_map_levels_to_gains():
    space = paper_space()
    d = uniform_design(301, 6)
    K = space.candidates(d)
    assert list(K.columns) == space.names and K.shape == (301, 6)
    assert K.index.name == "run" and K.index[0] == 1
    j, i = 17, 2
    expected = 0 + (30 / 300) * (d.table[j, i] - 1)
    assert K.iloc[j, i] == pytest.approx(expected)
    # Every level of every gain is used exactly once (U-type).
    for name, lv in zip(space.names, space.levels(301), strict=True):
        np.testing.assert_allclose(np.sort(K[name].to_numpy()), lv)
    with pytest.raises(ValueError, match=r"shape \(n, 6\)"):
        space.candidates(np.ones((5, 3), dtype=int))
    with pytest.raises(ValueError, match=r"levels must lie in 1\.\.3"):
        space.candidates(np.array([[1] * 6, [2] * 6, [4] * 6]))


def test_scale_and_contains():
    space = ParameterSpace([Factor("a", -1, 1), Factor("b", 0, 10)])
    K = space.scale(np.array([[0.0, 0.0], [0.5, 1.0]]))
    np.testing.assert_allclose(K, [[-1, 0], [0, 10]])
    assert space.contains(np.array([[0, 5], [2, 5]])).tolist() == [True, False]


@pytest.mark.parametrize(("build", "match"), [
    (lambda: Factor("a", 1, 1), "low < high"),
    (lambda: Factor("a", 2, 1), "low < high"),
    (lambda: Factor("a", float("nan"), 1), "low of factor 'a' must be finite"),
    (lambda: Factor("a", 0, float("inf")), "high of factor 'a' must be finite"),
    (lambda: Factor("", 0, 1), "name must be a non-empty string"),
    (lambda: Factor("a", "0", 1), "low of factor 'a' must be a real number"),
    (lambda: ParameterSpace([Factor("a", 0, 1), Factor("a", 0, 2)]), r"duplicated: \['a'\]"),
    (lambda: ParameterSpace([]), "at least one Factor"),
    (lambda: ParameterSpace.from_ranges({"a": (0, 1, 2)}), "pair"),
    (lambda: Factor("a", 0, 1).levels(1), "n must be >= 2"),
])
def test_bad_input(build, match):
    with pytest.raises(ValueError, match=match):
        build()


def test_with_range_and_lookup():
    space = paper_space().with_range("k_ele_i", 0, 6)
    assert space["k_ele_i"].high == 6
    assert space["k_ele_p"].high == 60
    with pytest.raises(KeyError, match="no factor named"):
        space["nope"]


def test_more_bad_input():
    space = ParameterSpace([Factor("a", 0, 1), Factor("b", 0, 2)])
    with pytest.raises(ValueError, match=r"K must have shape \(m, 2\)"):
        space.contains(np.zeros(2))
    with pytest.raises(ValueError, match=r"points must lie in \[0, 1\], got values in"):
        space.scale(np.array([[0.5, 1.5]]))
    with pytest.raises(ValueError, match="ranges must be a mapping"):
        ParameterSpace.from_ranges([("a", (0, 1))])
    with pytest.raises(ValueError, match="too wide"):
        Factor("a", -1e308, 1e308)
    with pytest.raises(ValueError, match="high of factor 'a' must be finite"):
        Factor("a", 0, 10**400)


def test_bounds_are_the_factors_and_read_only():
    space = ParameterSpace([Factor("kp", -1.5, 60), Factor("ki", 0, 0.25)])
    np.testing.assert_array_equal(space.lows, [-1.5, 0.0])
    np.testing.assert_array_equal(space.highs, [60.0, 0.25])
    with pytest.raises(ValueError, match="read-only"):
        space.lows[0] = 5.0  # shared by every caller: changing it in place is refused
    with pytest.raises(ValueError, match="read-only"):
        space.highs += 1.0
    assert space.lows[0] == -1.5 and space.highs[1] == 0.25
    names = space.names
    names.append("kd")  # a new list each time: the space keeps its own
    assert space.names == ["kp", "ki"]
