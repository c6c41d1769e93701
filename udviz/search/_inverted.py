"""A library's own optimisation loop, run in a helper thread and driven by ask/tell.

scipy's optimisers (differential evolution, Nelder-Mead) call an objective themselves, so
control is inverted: the loop runs in a helper thread whose objective hands each request
to the search's thread (:meth:`InvertedLoop.next`, through a queue) and waits for the
reply (:meth:`InvertedLoop.reply`). :meth:`InvertedLoop.close` (which the methods call
from their own ``close``, on completion, budget, cancellation or error) makes the waiting
objective raise, which ends the library's loop, and joins the thread.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["InvertedLoop"]


class _Stop(Exception):
    """Raised in the helper thread's objective to end the library's loop."""


class InvertedLoop:
    """One run of ``main()`` in a helper thread named ``name``; ``main`` calls :meth:`request`.

    Parameters
    ----------
    main : callable
        Runs the library's loop; its objective calls :meth:`request` for each value.
    name : str
        The helper thread's name.
    """

    def __init__(self, main: Callable[[], None], name: str) -> None:
        self._main = main
        self._name = name
        self._requests: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._replies: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._thread: threading.Thread | None = None
        self.finished = False

    def _run(self) -> None:
        try:
            self._main()
        except _Stop:
            pass
        except BaseException as exc:  # handed to next(), in the search's thread
            self._requests.put(("error", exc))
            return
        self._requests.put(("done", None))

    def request(self, payload: Any) -> Any:
        """In the helper thread: hand ``payload`` over and wait for the reply."""
        self._requests.put(("ask", payload))
        kind, value = self._replies.get()
        if kind == "stop":
            raise _Stop
        return value

    def next(self) -> Any | None:
        """In the search's thread: the next request, or None once the loop has ended.

        Starts the helper thread on the first call; re-raises the loop's error.
        """
        if self.finished:
            return None
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
            self._thread.start()
        kind, payload = self._requests.get()
        if kind == "ask":
            return payload
        self.finished = True
        self.close()
        if kind == "error":
            raise payload
        return None

    def reply(self, value: Any) -> None:
        """In the search's thread: the value the waiting request returns."""
        self._replies.put(("value", value))

    def close(self) -> None:
        """End the loop if it waits for a reply, and join its thread (for good)."""
        self.finished = True
        thread, self._thread = self._thread, None
        if thread is not None:
            self._replies.put(("stop", None))
            thread.join()
