"""Stored uniform designs: the best tables udviz's own optimiser found, kept in ``data/``.

``data/ud_tables.npz`` holds one ``uint16`` array per size under the key ``n{n}_s{s}`` (levels
1..n) and ``data/ud_tables.csv`` one line per size with its CD2 squared and how it was made.
Both are written by ``python -m udviz.design.build_tables``. Opening the archive reads only
its directory; a table is decompressed when it is asked for.
"""

from __future__ import annotations

import csv
import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

__all__ = ["StoredInfo", "data_dir", "load_table", "stored_sizes"]

TABLES_NPZ = "ud_tables.npz"
TABLES_CSV = "ud_tables.csv"


@dataclass(frozen=True)
class StoredInfo:
    """Index entry of a stored table."""

    n: int
    s: int
    cd2_squared: float
    start: str
    iterations: int
    restarts: int
    seed: int


def data_dir() -> Path:
    """Folder with the stored tables: the repository's ``data/`` or the wheel's copy."""
    source = Path(__file__).resolve().parents[2] / "data"
    if (source / TABLES_CSV).exists():
        return source
    return Path(str(resources.files("udviz") / "_data"))


@functools.lru_cache(maxsize=1)
def _index() -> dict[tuple[int, int], StoredInfo]:
    path = data_dir() / TABLES_CSV
    if not path.exists():
        return {}
    with path.open(newline="") as fh:
        rows = [r for r in csv.DictReader(line for line in fh if not line.startswith("#"))]
    out = {}
    for r in rows:
        info = StoredInfo(int(r["n"]), int(r["s"]), float(r["cd2_squared"]), r["start"],
                          int(r["iterations"]), int(r["restarts"]), int(r["seed"]))
        out[info.n, info.s] = info
    return out


@functools.lru_cache(maxsize=1)
def _archive() -> np.lib.npyio.NpzFile:
    return np.load(data_dir() / TABLES_NPZ)


def stored_sizes() -> dict[tuple[int, int], StoredInfo]:
    """Every stored ``(n, s)`` with its index entry."""
    return dict(_index())


def load_table(n: int, s: int) -> tuple[np.ndarray, StoredInfo] | None:
    """The stored table for ``(n, s)`` as int64 levels 1..n, or None if there is none."""
    info = _index().get((n, s))
    if info is None:
        return None
    return _archive()[f"n{n}_s{s}"].astype(np.int64), info
