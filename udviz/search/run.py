"""Background runs: a search in a worker thread, with progress, chunks and cancellation."""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

import pandas as pd

from udviz._validation import check_int, check_real
from udviz.problems import Problem
from udviz.search.orchestrate import check_hooks
from udviz.search.orchestrate import search as _orchestrate
from udviz.search.result import SearchResult

__all__ = ["SearchRun", "start"]


class SearchRun:
    """A search running in a worker thread (made by :func:`start`).

    Attributes
    ----------
    status : str
        ``"running"``, ``"done"``, ``"cancelled"`` or ``"failed"``.
    error : BaseException or None
        What made it fail.
    """

    def __init__(self, search: Callable[..., SearchResult], args: tuple, kwargs: dict,
                 on_progress: Callable | None, on_chunk: Callable | None,
                 on_done: Callable | None, nice: int = 0) -> None:
        self._search = search
        self._nice = nice
        self._args = args
        self._kwargs = kwargs
        self._user_progress = on_progress
        self._user_chunk = on_chunk
        self._on_done = on_done
        self._cancel = threading.Event()
        self._lock = threading.Lock()
        self._finished = threading.Event()
        self._chunks: list[pd.DataFrame] = []
        self._progress = (0, 0, float("inf"))
        self._result: SearchResult | None = None
        self.status = "running"
        self.error: BaseException | None = None
        self.started = time.monotonic()
        self.finished_at: float | None = None
        self._thread = threading.Thread(target=self._main, name="udviz-search", daemon=True)

    def _progress_cb(self, done: int, total: int, best: float) -> None:
        with self._lock:
            self._progress = (done, total, best)
        if self._user_progress is not None:
            self._user_progress(done, total, best)

    def _chunk_cb(self, frame: pd.DataFrame) -> None:
        with self._lock:
            self._chunks.append(frame)
        if self._user_chunk is not None:
            self._user_chunk(frame)

    def _main(self) -> None:
        try:
            if self._nice and sys.platform.startswith("linux"):
                # Linux keeps a niceness per thread; threads this one starts (the compiled
                # simulator's workers) inherit it.
                tid = threading.get_native_id()
                os.setpriority(os.PRIO_PROCESS, tid,
                               min(os.getpriority(os.PRIO_PROCESS, tid) + self._nice, 19))
            result = self._search(*self._args, **self._kwargs, cancel=self._cancel,
                                  on_progress=self._progress_cb, on_chunk=self._chunk_cb)
            with self._lock:
                self._result = result
                self.status = "cancelled" if result.info.get("cancelled") else "done"
        except BaseException as exc:  # reported through .status and .error
            with self._lock:
                self.error = exc
                self.status = "failed"
        finally:
            self.finished_at = time.monotonic()
            self._finished.set()
            if self._on_done is not None:
                self._on_done(self)

    @property
    def progress(self) -> tuple[int, int, float]:
        """``(runs done, total runs, best cost so far)``."""
        with self._lock:
            return self._progress

    @property
    def elapsed(self) -> float:
        """Seconds since the start (until the end once finished)."""
        end = self.finished_at if self.finished_at is not None else time.monotonic()
        return end - self.started

    def chunks(self) -> list[pd.DataFrame]:
        """The rows delivered so far, chunk by chunk."""
        with self._lock:
            return list(self._chunks)

    def done(self) -> bool:
        """Whether the search has ended (done, cancelled or failed)."""
        return self._finished.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Wait up to ``timeout`` seconds (None: until the end); returns :meth:`done`."""
        return self._finished.wait(_timeout(timeout))

    def cancel(self) -> None:
        """Ask the search to stop after the chunk in flight."""
        self._cancel.set()

    def result(self, timeout: float | None = None) -> SearchResult:
        """Wait for the end and return the (possibly partial) result.

        Raises
        ------
        TimeoutError
            If it has not ended within ``timeout`` seconds.
        Exception
            The search's own error, if it failed.
        """
        if not self._finished.wait(_timeout(timeout)):
            raise TimeoutError(f"search still running after {timeout} s")
        if self.error is not None:
            raise self.error
        assert self._result is not None
        return self._result


def _timeout(timeout: object) -> float | None:
    """``timeout`` as seconds >= 0 (at most threading.TIMEOUT_MAX), or None for no limit."""
    if timeout is None:
        return None
    t = check_real("timeout", timeout)
    if not 0 <= t <= threading.TIMEOUT_MAX:
        raise ValueError(f"timeout must be None or seconds in [0, {threading.TIMEOUT_MAX:g}], "
                         f"got {timeout!r}")
    return t


def start(search: Callable[..., SearchResult] | Problem, *args: Any,
          on_progress: Callable | None = None, on_chunk: Callable | None = None,
          on_done: Callable | None = None, nice: int = 0, **kwargs: Any) -> SearchRun:
    """Run a search in a worker thread and return at once.

    Two forms:

    - ``start(problem, method, size, **kwargs)`` runs the orchestrator,
      ``udviz.search.search(problem, method, size, **kwargs)``, e.g.
      ``start(problem, "sequd", 601, seed=1, n_per_stage=40)``;
    - ``start(search, *args, **kwargs)`` runs ``search(*args, **kwargs)`` for any search
      function: ``start(ud_search, problem, 31)``, ``start(METHODS["ga"], problem, 500)``
      or ``start(udviz.search.search, problem, "de", 300)``.

    Parameters
    ----------
    search : Problem or callable
        The problem (orchestrator form), or one of the search functions (``ud_search``,
        ``sequential_ud``, ..., a :class:`~udviz.search.MethodSpec`, or
        :func:`~udviz.search.search`).
    *args, **kwargs
        The method and size, then the search's arguments (orchestrator form), or the
        function's arguments. ``cancel``, ``on_progress`` and ``on_chunk`` are supplied
        here.
    on_progress : callable, optional
        ``on_progress(done, total, best)``, called in the worker thread.
    on_chunk : callable, optional
        ``on_chunk(frame)`` with each chunk of rows, in the worker thread.
    on_done : callable, optional
        ``on_done(run)`` when it ends, in the worker thread.
    nice : int
        How much to raise the worker thread's niceness above the calling thread's, 0 to
        19, as the ``nice`` command does (default 0; the result is at most 19, the
        lowest priority): the rest of the process, such as a web server's event loop,
        then takes the CPU first, the search the cores left. Linux keeps a niceness per
        thread (and the compiled simulator's worker threads inherit it); on other
        systems the worker runs at the process's priority whatever ``nice`` says.

    Returns
    -------
    SearchRun

    Raises
    ------
    ValueError
        If ``cancel`` is passed, ``nice`` is not an integer in [0, 19], or ``search`` is
        neither a Problem nor callable.
    """
    nice = check_int("nice", nice, minimum=0, maximum=19)
    for name in ("cancel",):
        if name in kwargs:
            raise ValueError(f"{name} is supplied by start(); use SearchRun.cancel()")
    check_hooks(executor=kwargs.get("executor"), on_progress=on_progress, on_chunk=on_chunk)
    if on_done is not None and not callable(on_done):
        raise ValueError(f"on_done must be callable or None, got {on_done!r}")
    if isinstance(search, Problem):
        search, args = _orchestrate, (search, *args)
    elif not callable(search):
        raise ValueError(f"start() takes a Problem (then a method and a size) or a search "
                         f"function, got {type(search).__name__}")
    if search is _orchestrate and len(args) + ("method" in kwargs) + ("size" in kwargs) < 3:
        raise ValueError("start(problem, method, size, ...) needs a method and a size, e.g. "
                         "start(problem, 'sequd', 601)")
    run = SearchRun(search, args, kwargs, on_progress, on_chunk, on_done, nice)
    run._thread.start()
    return run
