"""SearchResult: every run of a search, its best run, timings and how to reproduce it."""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

__all__ = ["SearchResult", "read_report"]


@dataclass
class SearchResult:
    """Outcome of a search.

    Attributes
    ----------
    runs : pandas.DataFrame
        One row per evaluated gain vector, in evaluation order: ``stage``, ``run``, the
        design levels ``level_<gain>`` (where the method has them), the gains, ``cost``,
        ``diverged``, ``feasible``, every metric, and ``rank`` (1 = best: feasible runs
        first, each group by cost).
    gains : list of str
        Gain names, in the problem's order.
    timings : dict
        Seconds spent on the design(s), the evaluations, and in total.
    info : dict
        Everything needed to reproduce the search (problem, options, ranges, method, n or
        budget, seed, design CD2, udviz version, whether it was cancelled).
    """

    runs: pd.DataFrame
    gains: list[str]
    timings: dict[str, float] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def best(self) -> pd.Series:
        """The best run (rank 1)."""
        if self.runs.empty:
            raise ValueError("the search evaluated no runs")
        return self.runs.loc[self.runs["rank"].idxmin()]

    @property
    def best_gains(self) -> dict[str, float]:
        """The best run's gains by name."""
        b = self.best
        return {g: float(b[g]) for g in self.gains}

    @property
    def cd2(self) -> float | None:
        """CD2 (the paper's square root) of the first stage's design, if it had one."""
        value = self.info.get("cd2_squared")
        return None if value is None else math.sqrt(value)

    def best_so_far(self) -> np.ndarray:
        """Best cost after each run (feasible runs only; inf until one is found)."""
        cost = np.where(self.runs["feasible"].to_numpy(dtype=bool),
                        self.runs["cost"].to_numpy(dtype=float), np.inf)
        return np.minimum.accumulate(cost) if len(cost) else cost.astype(float)

    def to_frame(self) -> pd.DataFrame:
        """A copy of :attr:`runs`."""
        return self.runs.copy()

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the report: ``# key: value`` header lines, then one row per run.

        The file is written to a temporary file beside ``path`` and renamed into place, so
        a failure leaves no half-written report.
        """
        path = Path(path)
        header = {**self.info, "gains": ",".join(self.gains),
                  **{f"time_{k}": v for k, v in self.timings.items()}}
        text = "".join(f"# {k}: {_encode(v)}\n" for k, v in header.items())
        body = self.runs.to_csv(index=False, float_format="%.17g", lineterminator="\n")
        directory = path.parent if str(path.parent) else Path(".")
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", newline="") as fh:
                fh.write(text)
                fh.write(body)
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # as an ordinary new file would be
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path


def _encode(value: Any) -> str:
    import json

    return json.dumps(value, default=_json_default)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, tuple):
        return list(o)
    return str(o)


def read_report(path: str | os.PathLike) -> SearchResult:
    """Read a report written by :meth:`SearchResult.to_csv` back into a SearchResult."""
    import json

    info: dict[str, Any] = {}
    lines = Path(path).read_text().splitlines(keepends=True)
    k = 0
    while k < len(lines) and lines[k].startswith("# "):
        key, _, value = lines[k][2:].rstrip("\n").partition(": ")
        info[key] = json.loads(value, parse_constant=float)
        k += 1
    from io import StringIO

    runs = pd.read_csv(StringIO("".join(lines[k:])))
    for col in ("diverged", "feasible"):
        if col in runs:
            runs[col] = runs[col].astype(bool)
    gains = info.pop("gains").split(",")
    timings = {key[5:]: info.pop(key) for key in list(info) if key.startswith("time_")}
    return SearchResult(runs, gains, timings, info)
