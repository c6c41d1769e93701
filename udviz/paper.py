"""The paper's published results, as data: its gains and figures for both examples.

Wang, Wang, Yang and Yang, "A Novel Method to Design Controller Parameters by Using
Uniform Design Algorithm". Used by the benchmarks and the notebooks to set udviz's figures
beside the paper's. Figures are as printed; see ``docs/choices.md`` for why they differ.
"""

from __future__ import annotations

import pandas as pd

__all__ = ["HELICOPTER_RESULTS", "QUADROTOR_GAINS", "helicopter_table"]

#: Tables 3-4: gains (k_ele_p, k_ele_d, k_ele_i, k_pit_p, k_pit_d, k_pit_i), overshoot %
#: (elevation, pitch) and ITAE in the paper's units (elevation, pitch; about 100 times the
#: SI integral).
HELICOPTER_RESULTS: dict[str, tuple[list[float], float, float, float, float]] = {
    "UD case 1 (n=301)": ([55.8, 37.8, 22.5, 38.8, 14.4, 0.00], 4.51, 0.84, 38.75, 0.84),
    "UD case 2 (n=601)": ([58.1, 43.5, 18.35, 48.9, 15.3, 0.13], 1.46, 0.00, 33.87, 0.87),
    "GA 1": ([47.38, 30.88, 19.61, 58.64, 20.29, 0.03], 0.00, 5.01, 51.09, 0.79),
    "GA 2": ([44.23, 40.46, 13.98, 58.03, 23.08, 0.69], 0.23, 0.66, 62.95, 1.72),
    "GA 3": ([44.52, 35.82, 19.24, 33.51, 10.24, 0.01], 6.64, 4.55, 67.16, 0.90),
    "GA 4": ([56.59, 44.86, 19.84, 42.66, 16.02, 0.19], 2.64, 0.46, 49.06, 1.14),
    "GA 5": ([42.42, 29.66, 17.09, 55.84, 9.99, 0.59], 3.31, 10.03, 54.56, 1.11),
    "GA 6": ([52.49, 39.40, 18.22, 57.66, 23.95, 0.29], 0.10, 1.02, 36.43, 1.35),
}

#: The quadrotor gains the paper quotes, k1..k12 in udviz's order, under two readings of
#: which gain is which (the notes' pairing diverges; the commented text's flies).
QUADROTOR_GAINS: dict[str, list[float]] = {
    "paper gains, notes' pairing (k1..k7 = 7, k8 = 24, ...)":
        [7, 7, 7, 7, 7, 7, 7, 24.0, 20.8, 17.6, 24.0, 12.8],
    "paper gains, pairing of its commented text (phi 24/12.8, theta 20.8/17.6, ...)":
        [24.0, 12.8, 20.8, 17.6, 7, 24.0, 7, 7, 7, 7, 7, 7],
}


def helicopter_table() -> pd.DataFrame:
    """Tables 3-4 as a DataFrame: one row per gain set, gains and the paper's figures."""
    from udviz.problems import helicopter_pid

    names = helicopter_pid().space.names
    rows = []
    for label, (gains, os_ele, os_pit, itae_ele, itae_pit) in HELICOPTER_RESULTS.items():
        rows.append({"gains": label, **dict(zip(names, gains, strict=True)),
                     "overshoot_ele": os_ele, "overshoot_pit": os_pit,
                     "itae_ele_x100": itae_ele, "itae_pit_x100": itae_pit})
    return pd.DataFrame(rows).set_index("gains")
