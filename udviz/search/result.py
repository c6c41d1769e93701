"""SearchResult: every run of a search, its best run, timings and how to reproduce it."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from udviz._validation import check_real
from udviz.space import RESERVED_NAMES, RESERVED_PREFIX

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

    def best_on_bounds(self, *, rtol: float = 1e-6) -> dict[str, str]:
        """Gains of the best run that sit on a bound of their range: ``{gain: "low"|"high"}``.

        A best point on a bound says the optimum may lie outside the ranges searched
        (widen them if the plant allows).

        Parameters
        ----------
        rtol : float
            The distance to a bound counted as on it, as a fraction of the range,
            ``0 <= rtol < 0.5``.

        Returns
        -------
        dict gain -> {"low", "high"}
            The best run's gains on a bound, in gain order; empty when the ranges are not
            recorded (``info["ranges"]``) or none is on a bound.

        Raises
        ------
        ValueError
            If ``rtol`` is not a finite real number in [0, 0.5), or there are no runs.
        """
        rtol = check_real("rtol", rtol)
        if not 0 <= rtol < 0.5:
            raise ValueError(f"rtol must be in [0, 0.5), got {rtol}")
        ranges = self.info.get("ranges") or {}
        best = self.best_gains
        out = {}
        for g, v in best.items():
            if g not in ranges:
                continue
            lo, hi = (float(x) for x in ranges[g])
            tol = rtol * (hi - lo)
            if v <= lo + tol:
                out[g] = "low"
            elif v >= hi - tol:
                out[g] = "high"
        return out

    def bounds_note(self) -> str | None:
        """One sentence naming the best run's gains on a bound (None when there are none).

        Returns
        -------
        str or None
            The sentence (each gain with its bound's value, from
            :meth:`best_on_bounds`), or None when no best gain sits on a bound.

        Raises
        ------
        ValueError
            If there are no runs.
        """
        on = self.best_on_bounds()
        if not on:
            return None
        ranges = self.info["ranges"]
        parts = [f"{g} = {ranges[g][0 if side == 'low' else 1]:g} "
                 f"({'lower' if side == 'low' else 'upper'} bound)" for g, side in on.items()]
        return (f"the best gains sit on their range's bound: {', '.join(parts)}; the "
                "optimum may lie outside the ranges searched")

    def influence(self, *, column: str = "cost", method: str = "main_effect",
                  log: bool = True, bins: int | None = None) -> pd.DataFrame:
        """Rank the gains by their influence on ``column`` over these runs.

        See :func:`udviz.search.analysis.influence` (same parameters, the gains are
        :attr:`gains`): ``"main_effect"`` is the share of the variance of log cost each gain
        explains alone, ``"src"`` the standardised coefficients of a linear fit.

        Returns
        -------
        pandas.DataFrame
            ``gain``, ``influence``, ``direction`` and ``rank``, most influential first.
        """
        from udviz.search.analysis import influence

        return influence(self.runs, self.gains, column=column, method=method, log=log,
                         bins=bins)

    def pareto(self, x: str, y: str, *, feasible_only: bool = False) -> pd.DataFrame:
        """The runs on the Pareto front of two metrics (both minimised), sorted by ``x``.

        Parameters
        ----------
        x, y : str
            Columns of :attr:`runs` (for example ``"itae_ele"`` and ``"overshoot_ele"``).
        feasible_only : bool
            Whether only feasible runs compete (the front of what the constraints allow).

        Returns
        -------
        pandas.DataFrame
            The rows of :attr:`runs` on the front (diverged runs and runs with a
            non-finite ``x`` or ``y`` never are), by increasing ``x``.

        Raises
        ------
        ValueError
            If ``x`` or ``y`` is not a column of :attr:`runs`.
        """
        from udviz._validation import check_bool
        from udviz.search.analysis import pareto_front

        feasible_only = check_bool("feasible_only", feasible_only)
        for name, col in (("x", x), ("y", y)):
            if not isinstance(col, str) or col not in self.runs.columns:
                raise ValueError(f"{name} must be a column of runs, got {col!r}; the "
                                 f"metrics are {', '.join(self.metric_columns())}")
        runs = self.runs[~self.runs["diverged"].to_numpy(dtype=bool)]
        if feasible_only:
            runs = runs[runs["feasible"].to_numpy(dtype=bool)]
        mask = pareto_front(runs[x].to_numpy(dtype=float), runs[y].to_numpy(dtype=float))
        return runs[mask].sort_values([x, y], kind="stable")

    def metric_columns(self) -> list[str]:
        """The metric columns of :attr:`runs`.

        The numeric columns other than the run's number, stage, levels, gains, rank and a
        robust run's worst variant (an index).
        """
        skip = {"stage", "run", "rank", "diverged", "feasible", "worst_variant", *self.gains}
        return [c for c in self.runs.columns
                if c not in skip and not c.startswith("level_")
                and pd.api.types.is_numeric_dtype(self.runs[c])
                and not pd.api.types.is_bool_dtype(self.runs[c])]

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

        The header holds :attr:`info`, ``runs`` (the row count) and ``udviz_version``
        (this udviz's, written whatever :attr:`info` says, so that a result built by
        hand or trimmed reads back), ``gains`` as a JSON list, ``dtypes`` (``float64``
        for every float column, ``int64`` for every integer one, so that a float column
        of whole numbers reads back as floats) and the timings as ``time_<part>``; every
        value is JSON. :func:`read_report` reads it back exactly (a narrower numeric
        column, float32 or int32, reads back with the same values as float64 or int64).

        Parameters
        ----------
        path : str or os.PathLike
            The file to write. A regular file is written to a unique temporary file beside
            it and renamed into place, so a failure leaves no half-written report (and an
            existing file keeps its mode); a symbolic link's target is written so and the
            link stays; a device or FIFO is written to directly.

        Returns
        -------
        pathlib.Path
            ``path``.

        Raises
        ------
        ValueError
            If ``path`` is empty, a folder, in a missing or unwritable folder, or an
            existing file without write permission (``is read-only``), whoever runs udviz.
        """
        from udviz import __version__
        from udviz._files import write_text

        # the reader's rule (_DTYPES): a float column reads back as float64 (written
        # %.17g, a float32 value is exact in it), an integer column as int64
        numeric = {c: "float64" if t.kind == "f" else "int64"
                   for c, t in self.runs.dtypes.items() if t.kind in "iuf"}
        header = {**self.info, "runs": len(self.runs), "udviz_version": __version__,
                  "gains": list(self.gains), "dtypes": numeric,
                  **{f"time_{k}": v for k, v in self.timings.items()}}
        text = "".join(f"# {k}: {_encode(v)}\n" for k, v in header.items())
        body = self.runs.to_csv(index=False, float_format="%.17g", lineterminator="\n")
        return write_text(path, text + body, what="report")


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


#: The columns every report has besides the gains (those come after ``run``).
_REQUIRED = ("stage", "run", "cost", "diverged", "feasible", "rank")
_BOOLEAN = {"True": True, "False": False}
#: The dtypes :meth:`SearchResult.to_csv` writes in a header's ``dtypes`` (numeric columns
#: only: ``diverged`` and ``feasible`` are bool, written True/False); a narrower float
#: would lose digits.
_DTYPES = ("float64", "int64")


def _report_path(path: object) -> str:
    """``path`` as a str, after checking it names an existing regular file (or a link to one).

    A missing file is left to the read (an OSError, FileNotFoundError); anything else that
    is not a regular file (a folder, a FIFO, a device, a socket) is refused, as reading it
    could hang or never end.
    """
    import stat

    from udviz._files import check_path

    name = check_path(path, "report")
    try:
        mode = os.stat(name).st_mode
    except FileNotFoundError:
        return name  # the read says so
    except OSError as exc:
        raise ValueError(f"report {name} cannot be read: {exc.strerror}") from None
    if not stat.S_ISREG(mode):
        kinds = [(stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO"),
                 (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                 (stat.S_ISSOCK, "a socket")]
        kind = next((k for test, k in kinds if test(mode)), "not a regular file")
        raise ValueError(f"report {name} is {kind}; a report is a regular file")
    return name


def read_report(path: str | os.PathLike) -> SearchResult:
    """Read a report written by :meth:`SearchResult.to_csv` back into a SearchResult.

    Only a complete report is read: its values come back exactly as they were written.

    Parameters
    ----------
    path : str or os.PathLike
        The report.

    Returns
    -------
    SearchResult

    Raises
    ------
    ValueError
        If ``path`` is not a str or os.PathLike, is empty, holds a NUL byte or names
        something other than a regular file (a folder, a FIFO, a device: after following
        symbolic links). With one message naming the file and what is wrong, if it is not
        a complete udviz report: no ``# key: value`` header or one without ``gains`` or ``runs``; a
        malformed header line (its line number given); missing columns (``stage``,
        ``run``, each gain, ``cost``, ``diverged``, ``feasible``, ``rank``); a row with
        too few or too many cells, a blank required cell, a non-number where a number
        belongs (``1_000`` and a number with spaces around it included: the writer writes
        neither), or a ``diverged``/``feasible`` cell other than ``True``/``False``; a
        ``run`` other than the row's number (runs are 1 to n in order) or a ``stage``
        below 1; a gain name that is reserved (:data:`udviz.space.RESERVED_NAMES`, or
        starting with ``level_``); a ``dtypes`` entry other than ``float64`` and
        ``int64``, the dtypes the writer writes; a last row cut short; or fewer or more
        rows than the header's ``runs``. Where the report
        was written by another udviz version, the message says which (or that it is from
        before reports recorded their version).
    OSError
        If the file does not exist or cannot be read.
    """
    import csv
    import io
    import json

    name = _report_path(path)
    try:
        text = Path(name).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"report {name}: not a udviz report (not UTF-8 text)") from None
    header_end = 0
    while text.startswith("#", header_end):
        stop = text.find("\n", header_end)
        header_end = len(text) if stop < 0 else stop + 1
    note = _version_note(text[:header_end], whole=header_end < len(text))

    def fail(where: int | None, problem: str) -> ValueError:
        at = "" if where is None else f", line {where}"
        return ValueError(f"report {name}{at}: {problem}{note}")

    info: dict[str, Any] = {}
    lines: dict[str, int] = {}  # the header line of each key
    header = text[:header_end].split("\n") if header_end else []
    if header and header[-1] == "":
        header.pop()  # after the last line end (a header cut short has none)
    for number, line in enumerate(header, start=1):
        key, sep, value = line[2:].partition(": ") if line.startswith("# ") else ("", "", "")
        if not (key and sep):
            raise fail(number, f"malformed header line {line[:60]!r} (it must be "
                               "'# key: value', the value JSON)")
        if key in info:
            raise fail(number, f"malformed header: the key {key!r} is repeated")
        lines[key] = number
        try:
            info[key] = json.loads(value, parse_constant=float)
        except json.JSONDecodeError as exc:
            raise fail(number, f"malformed header line: the value of {key!r} is not JSON "
                               f"({exc.msg}, column {exc.colno})") from None
    if not header:
        raise fail(None, "not a udviz report (no '# key: value' header lines)")
    for key in ("gains", "runs"):
        if key not in info:
            raise fail(None, f"not a udviz report (its header has no {key!r} line)")
    gains = _header_gains(info.pop("gains"))
    if gains is None:
        raise fail(lines["gains"], "malformed header: 'gains' must be a list of different, "
                                   "non-empty gain names")
    reserved = [g for g in gains if g in RESERVED_NAMES or g.startswith(RESERVED_PREFIX)]
    if reserved:
        raise fail(lines["gains"], f"malformed header: 'gains' names {reserved[0]!r}, one "
                                   f"of udviz's own column names; reserved are "
                                   f"{list(RESERVED_NAMES)} and any name starting with "
                                   f"{RESERVED_PREFIX!r}")
    types = info.pop("dtypes", None)
    if types is None:  # before reports recorded them: the gains and costs are floats
        types = {c: "float64" for c in [*gains, "cost"]}
    elif not isinstance(types, dict):
        raise fail(lines["dtypes"], f"malformed header: 'dtypes' must map columns to "
                                    f"numeric dtypes, got {types!r}")
    else:
        for col, dtype in types.items():
            if dtype not in _DTYPES:
                raise fail(lines["dtypes"], f"malformed header: 'dtypes' gives column "
                                            f"{col!r} the dtype {dtype!r}; only "
                                            f"{' and '.join(_DTYPES)} are written")
    expected = info["runs"]
    if isinstance(expected, bool) or not isinstance(expected, int) or expected < 0:
        raise fail(None, f"malformed header: 'runs' must be a count >= 0, got {expected!r}")

    body = text[header_end:]
    reader = csv.reader(io.StringIO(body, newline=""))
    try:
        columns = next(reader, None)
        records = [(len(header) + reader.line_num, cells) for cells in reader]
    except csv.Error as exc:
        raise fail(len(header) + reader.line_num, f"malformed CSV ({exc})") from None
    if not columns:
        raise fail(len(header) + 1, "no column line after the header (the report is cut "
                                    "short)")
    repeated = sorted({c for c in columns if columns.count(c) > 1})
    if repeated:
        raise fail(len(header) + 1, f"repeated columns {', '.join(map(repr, repeated))}")
    required = [*_REQUIRED[:2], *gains, *_REQUIRED[2:]]
    missing = [c for c in required if c not in columns]
    if missing:
        raise fail(len(header) + 1, f"missing columns {', '.join(map(repr, missing))} "
                                    f"(a report has {', '.join(required)})")
    width = len(columns)
    place = {c: columns.index(c) for c in required}
    extra = {c: columns.index(c) for c in types if c in columns and c not in place}
    count = (f"{len(records)} row{'' if len(records) == 1 else 's'} where its header says "
             f"runs: {expected}" if len(records) != expected else "")
    for k, (number, cells) in enumerate(records):
        if not cells:
            raise fail(number, "blank line (a report has none)")
        last = k == len(records) - 1
        if last and (len(cells) < width or not body.endswith("\n")):
            got = (f"{len(cells)} of {width} cells" if len(cells) < width
                   else "no line end")
            raise fail(number, f"the last row is cut short ({got}): the report is "
                               f"incomplete{'; ' + count if count else ''}")
        if len(cells) != width:
            raise fail(number, f"{len(cells)} cells where the column line has {width}")
        for col, j in [*place.items(), *extra.items()]:
            cell = cells[j]
            if cell == "":
                if col not in place:
                    continue  # a metric may be NaN, written blank
                raise fail(number, f"blank {col!r} cell")
            if col in ("diverged", "feasible"):
                if cell not in _BOOLEAN:
                    raise fail(number, f"{col!r} must be True or False, got {cell!r}")
                continue
            try:
                value = float(cell)
            except ValueError:
                value = None
            if value is None:
                raise fail(number, f"{col!r} must be a number, got {cell!r}")
            if "_" in cell or cell != cell.strip():
                raise fail(number, f"{col!r} must be a number as reports write them (no "
                                   f"'_', no spaces around it), got {cell!r}")
            if col == "run" and cell != str(k + 1):
                raise fail(number, f"'run' must be {k + 1} here (runs are numbered 1 to "
                                   f"{len(records)} in order), got {cell!r}")
            if col == "stage" and not value >= 1:
                raise fail(number, f"'stage' must be >= 1, got {cell!r}")
    if count:
        raise fail(None, f"{count}: the report is incomplete or was edited")
    if not records and not body.endswith("\n"):
        raise fail(len(header) + 1, "the column line is cut short (no line end)")
    try:
        runs = pd.read_csv(io.StringIO(body), dtype={"diverged": str, "feasible": str})
    except (ValueError, pd.errors.ParserError) as exc:  # checked above: not expected
        raise fail(None, f"malformed CSV ({exc})") from None
    for col in ("diverged", "feasible"):
        runs[col] = runs[col].map(_BOOLEAN).astype(bool)
    problem = _cast(runs, types)
    if problem:
        raise fail(lines.get("dtypes"), f"malformed header: 'dtypes' {problem}")
    timings = {key[5:]: info.pop(key) for key in list(info) if key.startswith("time_")}
    return SearchResult(runs, gains, timings, info)


def _cast(runs: pd.DataFrame, types: Any) -> str:
    """Give ``runs``' columns the header's dtypes; what is wrong with them, if anything."""
    if not isinstance(types, dict):
        return f"must map columns to numeric dtypes, got {types!r}"
    for col, name in types.items():
        if col not in runs.columns:
            return f"names the column {col!r}, which the report does not have"
        try:
            dtype = np.dtype(name)
        except TypeError:
            dtype = None
        if dtype is None or dtype.kind not in "iuf":
            return f"gives column {col!r} the dtype {name!r}; only numeric ones are written"
        try:
            cast = runs[col].astype(dtype)
        except (TypeError, ValueError, OverflowError):
            cast = None
        if cast is None or (dtype.kind in "iu" and not (cast == runs[col]).all()):
            return f"says column {col!r} holds {name} values; it does not"
        runs[col] = cast
    return ""


def _header_gains(value: Any) -> list[str] | None:
    """The gain names of a header's ``gains``: a JSON list, or (older) one comma string."""
    gains = value.split(",") if isinstance(value, str) else value
    if (not isinstance(gains, list) or not gains
            or not all(isinstance(g, str) and g for g in gains)
            or len(set(gains)) != len(gains)):
        return None
    return gains


def _version_note(header: str, *, whole: bool) -> str:
    """What a message adds about the udviz version that wrote a report's header.

    A header without ``udviz_version`` is from before reports recorded it, if it is
    ``whole`` (something follows it): a header cut short may have lost that line.
    """
    import json

    from udviz import __version__

    if not header:
        return ""
    for line in header.split("\n"):
        if line.startswith("# udviz_version: "):
            try:
                version = json.loads(line[len("# udviz_version: "):])
            except json.JSONDecodeError:
                version = line[len("# udviz_version: "):]
            if version == __version__:
                return ""
            return f" (written by udviz {version}; this is udviz {__version__})"
    if not whole:
        return ""
    return (f" (its header has no udviz_version: written by a udviz from before reports "
            f"recorded their version; this is udviz {__version__})")
