"""The ``udviz`` command line: ``udviz search ...``, ``udviz scene ...`` and ``udviz design``.

It only parses arguments and calls the library. Bad input is one line on stderr and exit
code 2, with nothing written.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from udviz.search.protocol import MissingDependencyError

if TYPE_CHECKING:
    from udviz.problems import Problem
    from udviz.search.run import SearchRun

__all__ = ["main"]


class UsageError(Exception):
    """Bad command-line input: reported as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, no usage block
        raise UsageError(message)


def _parser() -> argparse.ArgumentParser:
    from udviz.problems import problem_names
    from udviz.search import METHODS

    problems = ", ".join(problem_names())
    by_n = [m for m, spec in METHODS.items() if spec.size == "n"]
    parser = _Parser(prog="udviz", description="Controller gains by uniform-design search.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    s = sub.add_parser("search", help="search the gains of a problem")
    s.add_argument("problem", help=f"one of {problems}")
    s.add_argument("--method", choices=list(METHODS),
                   help="search method (default sequd, the recommended one; ud when --n is "
                        "given)")
    s.add_argument("--n", type=_int_arg, help=f"runs of the UD (methods {', '.join(by_n)}; "
                                         "default 301)")
    s.add_argument("--budget", type=_int_arg, help="runs in all (other methods; default 601)")
    s.add_argument("--range", action="append", default=[], metavar="GAIN=LOW:HIGH",
                   help="replace a gain's range, e.g. k_ele_i=0:30 (repeatable)")
    s.add_argument("--index", help="ise, iae, itae, itse or overshoot")
    s.add_argument("--horizon", type=_real_arg, help="simulated time, s")
    s.add_argument("--constraint", action="append", default=[],
                   help='a bound such as "overshoot_pit<=5" (repeatable)')
    s.add_argument("--uncertain", action="append", default=[], metavar="PARAM=LOW:HIGH",
                   help="an uncertain plant parameter and its range, as factors of the "
                        "nominal value (e.g. Je=0.8:1.2; repeatable): the search scores "
                        "every gain vector on plant variants")
    s.add_argument("--samples", type=_int_arg,
                   help="plant variants with --uncertain (a uniform design; default 16)")
    s.add_argument("--aggregate",
                   help="mean, worst (default) or a quantile in (0, 1) of the variants' "
                        "costs, with --uncertain")
    s.add_argument("--absolute", action="store_true",
                   help="--uncertain ranges are values, not factors of the nominal value")
    s.add_argument("--seed", type=_int_arg, default=0)
    s.add_argument("--csv", type=_file_path, help="write the report to this file")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    v = sub.add_parser("scene", help="write a standalone 3D replay (HTML) of a run")
    v.add_argument("problem", help=f"one of {problems} (those with a 3D model)")
    v.add_argument("--html", type=_file_path, required=True, help="the HTML file to write")
    v.add_argument("--gains", help="comma-separated gains in the problem's order, e.g. "
                                   "--gains=-1,2,... when the first is negative (default: "
                                   "the best of a UD search with --n runs)")
    v.add_argument("--n", type=_int_arg, default=301, help="runs of that UD search (default 301)")
    v.add_argument("--horizon", type=_real_arg, help="simulated time, s")
    v.add_argument("--fps", type=_real_arg, default=25.0, help="frames per second (default 25)")
    d = sub.add_parser("design", help="print a uniform design table and its CD2")
    d.add_argument("n", type=_int_arg)
    d.add_argument("s", type=_int_arg)
    d.add_argument("--method", default="auto", choices=("auto", "glp", "glp-loo", "optimized"))
    d.add_argument("--seed", type=_int_arg, default=0)
    return parser


def _file_path(text: str) -> str:
    """A path argument, kept as typed; an empty one is refused.

    It stays a str: ``Path("out/")`` would drop the trailing separator (and ``Path("")``
    would be the folder "."), so a path naming a folder is refused by the writer's checks
    instead of writing a file named ``out``.
    """
    if not text:
        raise argparse.ArgumentTypeError("must name a file, got ''")
    return text


def _number(text: str) -> float:
    """``float(text)``, refusing what Python's float takes but a number is not written as.

    ``1_000`` (digit grouping) and a number with spaces around it raise ValueError, as a
    non-number does.
    """
    if "_" in text or text != text.strip():
        raise ValueError(f"not a plain number: {text!r}")
    return float(text)


def _real_arg(text: str) -> float:
    """An argparse type: a number as :func:`_number` reads it."""
    try:
        return _number(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"invalid float value: {text!r} (a number must look like 2.5 or 1e-3: no '_', "
            "no spaces)") from None


def _int_arg(text: str) -> int:
    """An argparse type: an integer, refusing ``1_000`` and spaces around it."""
    if "_" in text or text != text.strip():
        raise argparse.ArgumentTypeError(
            f"invalid int value: {text!r} (an integer must look like 12 or -3: no '_', no "
            "spaces)")
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid int value: {text!r}") from None


def _parse_range(text: str, option: str = "--range",
                 example: str = "GAIN=LOW:HIGH (e.g. k_ele_i=0:30)") -> tuple[str,
                                                                          tuple[float, float]]:
    name, sep, rest = text.partition("=")
    low, sep2, high = rest.partition(":")
    try:
        if not (sep and sep2 and name):
            raise ValueError
        lo, hi = _number(low), _number(high)
    except ValueError:
        raise UsageError(f"{option} must look like {example}, got {text!r}") from None
    return name.strip(), (lo, hi)


def _parse_ranges(texts: list[str], option: str = "--range", what: str = "gain",
                  example: str = "GAIN=LOW:HIGH (e.g. k_ele_i=0:30)") -> dict[
                      str, tuple[float, float]]:
    """Each ``NAME=LOW:HIGH`` of a repeated option, refusing a name given twice."""
    out: dict[str, tuple[float, float]] = {}
    for text in texts:
        name, bounds = _parse_range(text, option, example)
        if name in out:
            raise UsageError(f"{option} names {name} twice; give each {what} once")
        out[name] = bounds
    return out


def _check_writable(path: str | Path, option: str = "--csv") -> None:
    """Refuse, before any work, a path the library's writer would refuse (one line, exit 2).

    The checks are :func:`udviz._files.check_writable`'s, the ones the report and the
    HTML replay are written with: a folder, a missing or unwritable folder, a socket, a
    symlink loop, a path ending in a separator (it names a folder) and an existing file
    without write permission (root included).
    """
    from udviz._files import check_writable

    try:
        check_writable(path, what=option)
    except ValueError as exc:
        raise UsageError(str(exc)) from None


class _Bar:
    def __init__(self, stream) -> None:
        self.stream = stream
        import time

        self.t0 = time.monotonic()
        self._time = time.monotonic

    def __call__(self, done: int, total: int, best: float) -> None:
        if done == 0 or total == 0:
            return  # nothing to show before the first chunk
        self.drawn = True
        width = 30
        frac = done / total if total else 1.0
        fill = int(width * frac)
        best_txt = f"{best:.6g}" if math.isfinite(best) else "-"
        self.stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total} runs "
                          f"{self._time() - self.t0:6.1f} s  best {best_txt}")
        self.stream.flush()

    drawn = False

    def close(self) -> None:
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()


def _problem(name: str, **options):
    """The registered problem ``name`` with ``options`` (a UsageError names the choices)."""
    from udviz.problems import problem_names, problem_spec

    if name not in problem_names():
        raise UsageError(f"unknown problem {name!r}; choose one of "
                         f"{', '.join(problem_names())}")
    return problem_spec(name).make(**options)


def _search(args: argparse.Namespace) -> int:
    from udviz.search import method_spec, parse_constraint, start

    if args.csv is not None:
        _check_writable(args.csv)
    options = {}
    if args.range:
        options["ranges"] = _parse_ranges(args.range)
    if args.index is not None:
        options["index"] = args.index
    if args.horizon is not None:
        options["horizon"] = args.horizon
    problem = _problem(args.problem, **options)
    if args.uncertain:
        uncertain = _parse_ranges(args.uncertain, "--uncertain", "parameter",
                                  "PARAM=LOW:HIGH (e.g. Je=0.8:1.2)")
        problem = problem.robust(
            uncertain, samples=16 if args.samples is None else args.samples,
            aggregate="worst" if args.aggregate is None else args.aggregate,
            relative=not args.absolute)
    elif args.samples is not None or args.aggregate is not None or args.absolute:
        raise UsageError("--samples, --aggregate and --absolute need --uncertain")
    if args.method is None:  # --n names the one-shot UD's size; otherwise the recommended one
        args.method = "ud" if args.n is not None else "sequd"
    method = method_spec(args.method)
    if method.size == "n":
        if args.budget is not None:
            raise UsageError(f"--budget is for the other methods; method {args.method} "
                             "takes --n")
        total = 301 if args.n is None else args.n
    else:
        if args.n is not None:
            raise UsageError(f"--n is for the UD methods; method {args.method} takes "
                             "--budget")
        total = 601 if args.budget is None else args.budget
    method.check(problem.space, total)
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    if args.constraint:  # check the metric names before any long run
        metrics = ["cost", *problem.metrics]
        for text in args.constraint:
            c = parse_constraint(text)
            if c.metric not in metrics:
                raise UsageError(f"--constraint {text!r}: unknown metric {c.metric!r}; "
                                 f"metrics are {', '.join(problem.metrics)}")
    bar = None if args.quiet else _Bar(sys.stderr)
    with _CtrlC() as ctrl_c:  # Ctrl-C: stop after the chunk in flight, report
        run = start(problem, args.method, total, seed=args.seed,
                    constraints=args.constraint or None)
        ctrl_c.attach(run)
        return _report(args, problem, run, bar, total)


def _report(args: argparse.Namespace, problem: Problem, run: SearchRun,
            bar: _Bar | None, total: int) -> int:
    """Wait for the search with a progress bar, print its best run and write the CSV."""
    while not run.done():
        if bar is not None:
            bar(*run.progress)
        run.wait(0.1)
    if bar is not None:
        bar(*run.progress)
        bar.close()
    if run.status == "failed" and isinstance(run.error, ValueError):
        raise UsageError(str(run.error))  # bad arguments found by the search itself
    result = run.result()
    interrupted = bool(result.info.get("cancelled"))
    if result.runs.empty:
        print("udviz: interrupted before any run finished", file=sys.stderr)
        return 130
    best = result.best
    print(f"{args.problem}, method {args.method}, {len(result.runs)} runs of {total}, "
          f"{result.timings['total']:.2f} s")
    if result.info.get("stopped"):
        print(f"note: {result.info['stopped']}")
    bounds = result.bounds_note()
    if bounds is not None:
        print(f"note: {bounds}")
    rows = [(g, best[g]) for g in problem.space.names]
    rows += [("cost", best["cost"])]
    if problem.uncertainty is not None:
        u = problem.uncertainty
        print(f"robust: {u.samples} plant variants of {', '.join(u.ranges)}, cost = "
              f"{u.aggregate} over them")
        rows += [(c, best[c]) for c in ("cost_nominal", "cost_worst")]
    metric_cols = [c for c in result.runs.columns if c.startswith(("itae_", "overshoot_"))]
    rows += [(c, best[c]) for c in metric_cols]
    if args.constraint:
        rows.append(("feasible", bool(best["feasible"])))
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        text = f"{value:.6g}" if isinstance(value, float | np.floating) else str(value)
        print(f"  {name:<{width}}  {text}")
    if args.csv is not None:
        result.to_csv(args.csv)
        print(f"report written to {args.csv}")
    return 130 if interrupted else 0


class _CtrlC:
    """While in its block, Ctrl-C (SIGINT) cancels the attached search; a second interrupts.

    The first press only sets the search's cancel flag: the search stops after the chunk
    in flight, and its partial report is printed and written (a press before the search
    is attached cancels it when it is). A handler rather than a KeyboardInterrupt caught
    around the wait: the exception would be raised wherever the main thread is, inside
    ``threading``'s own waits too, where it can leave a lock half-released. Where SIGINT
    is ignored (a job started in the background) or was not set from Python, and outside
    the main thread (where Python delivers no signals), no handler is installed.
    """

    def __init__(self) -> None:
        self.run: SearchRun | None = None
        self.pressed = False
        self._previous: Any = None

    def attach(self, run: SearchRun) -> None:
        """The search to cancel."""
        self.run = run
        if self.pressed:
            run.cancel()

    def __call__(self, signum: int, frame: Any) -> None:
        if self.pressed:
            raise KeyboardInterrupt
        self.pressed = True
        if self.run is not None:
            self.run.cancel()

    def __enter__(self) -> _CtrlC:
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGINT)
            if previous is not None and previous is not signal.SIG_IGN:
                self._previous = previous
                signal.signal(signal.SIGINT, self)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


def _scene(args: argparse.Namespace) -> int:
    from udviz.problems import PROBLEMS
    from udviz.search import method_spec, ud_search
    from udviz.viz import MACHINES, Replay
    from udviz.viz.replay import check_fps

    options = {} if args.horizon is None else {"horizon": args.horizon}
    problem = _problem(args.problem, **options)
    if problem.machine not in MACHINES:
        with_3d = [n for n, spec in PROBLEMS.items() if spec.machine in MACHINES]
        raise UsageError(f"problem {args.problem!r} has no 3D model; those with one: "
                         f"{', '.join(with_3d)}")
    _check_writable(args.html, "--html")
    try:  # before anything is simulated
        check_fps(args.fps, problem.horizon)
    except ValueError as exc:
        raise UsageError(f"--{exc}") from None
    names = problem.space.names
    if args.gains is not None:
        try:
            gains = [_number(g) for g in args.gains.split(",")]
        except ValueError:
            raise UsageError(f"--gains must be {len(names)} comma-separated numbers "
                             f"({', '.join(names)}), got {args.gains!r}") from None
        if len(gains) != len(names):
            raise UsageError(f"--gains needs {len(names)} numbers ({', '.join(names)}), "
                             f"got {len(gains)}")
        if not all(math.isfinite(g) for g in gains):
            raise UsageError(f"--gains must be finite numbers, got {args.gains!r}")
        # Given gains are replayed as they are, inside the default ranges or not.
        problem = _problem(args.problem, **options, strict=False)
        label = "given gains"
    else:
        method_spec("ud").check(problem.space, args.n)
        best = ud_search(problem, args.n).best
        gains = [float(best[g]) for g in names]
        label = f"best of UD n={args.n} (run {int(best['run'])}, cost {best['cost']:.4g})"
    replay = Replay.from_problem(problem, np.array([gains]), [label], fps=args.fps)
    traj = replay.traj
    replay.to_html(args.html)
    print(f"{label}: " + ", ".join(f"{n}={g:g}" for n, g in zip(names, gains, strict=True)))
    print(f"3D replay written to {args.html}" + (" (the run diverged)"
                                                 if traj.diverged[0] else ""))
    return 0


def _design(args: argparse.Namespace) -> int:
    from udviz.design import uniform_design

    d = uniform_design(args.n, args.s, method=args.method, seed=args.seed)
    width = len(str(d.n))
    for row in d.table:
        print(" ".join(f"{v:>{width}}" for v in row))
    print(f"U_{d.n}({d.n}^{d.s}), method {d.method}: CD2 = {d.cd2:.8g}, "
          f"CD2 squared = {d.cd2_squared:.8g}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    try:
        args = _parser().parse_args(argv)
        commands = {"search": _search, "scene": _scene, "design": _design}
        return commands[args.command](args)
    except (UsageError, ValueError, MissingDependencyError) as exc:
        print(f"udviz: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a file that could not be written after all (disk full, ...)
        print(f"udviz: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("udviz: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
