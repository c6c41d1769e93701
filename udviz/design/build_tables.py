"""Build the stored uniform designs in ``data/`` with udviz's own optimiser.

Usage::

    python -m udviz.design.build_tables            # every default size (about 15 min, 2 cores)
    python -m udviz.design.build_tables --sizes 13x4 30x3   # rebuild these, keep the rest

Sizes: every n in 2..100 with s <= 12, and n in {101, 151, 201, 301, 401, 501, 601, 801,
1001} with s <= 12 (s never above :func:`udviz.design.max_factors`), so that every stage
design of sequential UD up to 12 gains is read, not optimised at run time. Each table starts from
the better GLP / GLP-LOO lattice and is improved by threshold accepting with a fixed
iteration count and seed, so the build is reproducible. The output is written atomically:
an interrupted build leaves the old files in place.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from udviz.design.core import _start_table, max_factors
from udviz.design.optimize import optimize_table
from udviz.design.tables import TABLES_CSV, TABLES_NPZ

LARGE_N = (101, 151, 201, 301, 401, 501, 601, 801, 1001)
SEED = 20260101


def default_sizes() -> list[tuple[int, int]]:
    """Every (n, s) the project stores."""
    sizes = [(n, s) for n in range(2, 101) for s in range(1, 13)]
    sizes += [(n, s) for n in LARGE_N for s in range(1, 13)]
    return [(n, s) for n, s in sizes if s <= max_factors(n)]


def effort(n: int, s: int) -> tuple[int, int]:
    """Iterations per restart and restarts used for a stored table."""
    if s == 1:
        return 1, 1  # every permutation of 1..n is the same one-column design
    if s > 8 and n <= 100:  # the 9..12-column tables of sequential UD's stages
        return 500_000, 4
    if n <= 30:
        return 2_000_000, 20
    if n <= 100:
        return 1_000_000, 4
    return 4_000_000, 1


def build_one(size: tuple[int, int]) -> tuple[int, int, np.ndarray, float, str, int, int]:
    """Optimise one size; returns (n, s, table, cd2_squared, start, iterations, restarts)."""
    n, s = size
    start, start_name = _start_table(n, s, SEED)
    iterations, restarts = effort(n, s)
    res = optimize_table(start, iterations=iterations, restarts=restarts, seed=SEED)
    return n, s, res.table, res.cd2_squared, start_name, iterations, restarts


def _existing(folder: Path, skip: set[tuple[int, int]]) -> list[tuple]:
    """Tables already in ``folder`` (as build results), except the sizes in ``skip``."""
    if not (folder / TABLES_CSV).exists():
        return []
    with (folder / TABLES_CSV).open(newline="") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    with np.load(folder / TABLES_NPZ) as archive:
        return [(int(r["n"]), int(r["s"]), archive[f"n{r['n']}_s{r['s']}"].astype(np.int64),
                 float(r["cd2_squared"]), r["start"], int(r["iterations"]),
                 int(r["restarts"])) for r in rows if (int(r["n"]), int(r["s"])) not in skip]


def _parse_size(text: str) -> tuple[int, int]:
    try:
        n, s = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 30x3, got {text!r}") from None
    return n, s


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[2] / "data")
    parser.add_argument("--sizes", type=_parse_size, nargs="*", help="e.g. 13x4 30x3")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args(argv)
    sizes = args.sizes or default_sizes()
    # Largest first so the pool's tail is made of quick jobs.
    sizes = sorted(sizes, key=lambda ns: -ns[0] * ns[0] * ns[1])
    t0 = time.perf_counter()
    results = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for k, r in enumerate(pool.map(build_one, sizes), 1):
            results.append(r)
            print(f"[{k}/{len(sizes)} {time.perf_counter() - t0:7.1f}s] n={r[0]} s={r[1]} "
                  f"cd2^2={r[3]:.6g} from {r[4]}", file=sys.stderr, flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.sizes:  # a partial build replaces those sizes and keeps the others
        results += _existing(args.out, {(r[0], r[1]) for r in results})
    results.sort(key=lambda r: (r[0], r[1]))
    arrays = {f"n{n}_s{s}": table.astype(np.uint16) for n, s, table, *_ in results}
    buf = io.StringIO()
    buf.write("# Uniform designs U_n(n^s) made by python -m udviz.design.build_tables\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["n", "s", "cd2_squared", "start", "iterations", "restarts", "seed"])
    for n, s, _, value, start, iterations, restarts in results:
        writer.writerow([n, s, repr(value), start, iterations, restarts, SEED])
    with tempfile.NamedTemporaryFile(dir=args.out, suffix=".npz", delete=False) as tmp_npz:
        np.savez_compressed(tmp_npz, **arrays)
    with tempfile.NamedTemporaryFile("w", dir=args.out, suffix=".csv", delete=False) as tmp_csv:
        tmp_csv.write(buf.getvalue())
    for tmp in (tmp_npz.name, tmp_csv.name):
        os.chmod(tmp, 0o644)
    os.replace(tmp_npz.name, args.out / TABLES_NPZ)
    os.replace(tmp_csv.name, args.out / TABLES_CSV)
    print(f"wrote {len(results)} tables to {args.out} in {time.perf_counter() - t0:.0f} s",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
