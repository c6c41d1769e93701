"""Standalone HTML replays: viser's client with the recording inside, no server needed.

:class:`Recorder` is the part of :class:`~udviz.viz.Replay` that records it
(:meth:`~Recorder.to_html`) and shows the recording inline in a notebook
(:meth:`~Recorder.embed`, an :class:`Embedded`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from udviz._validation import check_bool, check_int
from udviz.viz.server import quiet

if TYPE_CHECKING:
    pass

__all__ = ["Embedded", "Recorder"]


class Embedded:
    """A standalone replay shown inline in a notebook (an ``iframe`` holding the HTML).

    Parameters
    ----------
    html : str
        The standalone replay.
    height : int
        Height of the ``iframe``, px.
    """

    def __init__(self, html: str, height: int) -> None:
        self.html = html
        self.height = height

    def _repr_html_(self) -> str:
        import html as html_lib

        return (f'<iframe srcdoc="{html_lib.escape(self.html, quote=True)}" '
                f'style="width:100%;height:{self.height}px;border:0" '
                'title="udviz 3D replay"></iframe>')


class Recorder:
    """Recording a replay as standalone HTML (mixed into :class:`~udviz.viz.Replay`).

    The replay supplies the runs and frames (``labels``, ``fps``, ``times``) and draws
    the scene (``_view``, ``_draw``, ``_apply``); a view of it draws on a private
    recording server, so a live viewer of the same replay is left alone.
    """

    def embed(self, *, runs: Sequence[int] | None = None, height: int = 480) -> Embedded:
        """The standalone replay (:meth:`to_html`) for a notebook cell to show inline.

        Parameters
        ----------
        runs : sequence of int, optional
            As for :meth:`to_html`.
        height : int
            Height of the cell's frame, px, 100 to 4000.

        Returns
        -------
        Embedded
        """
        height = check_int("height", height, minimum=100, maximum=4000)
        return Embedded(self.to_html(runs=runs), height)

    def to_html(self, path: str | Path | None = None, *, runs: Sequence[int] | None = None,
                dark_mode: bool = False) -> str:
        """A standalone HTML replay (viser's client with the recording inside).

        It plays, loops and scrubs in a browser opened from a file, with no server and no
        network. ``runs`` are the runs to draw (default: the main run and the replay's
        ghost, or without a ghost the first run and a second one when there is one); the
        HTML is returned and, with ``path``, written there (whole or not at all).

        Parameters
        ----------
        path : str or pathlib.Path, optional
            Where to write it: checked before anything is drawn, then written as
            :meth:`~udviz.SearchResult.to_csv` writes a report (a regular file through a
            unique temporary file beside it, renamed into place; a symbolic link's target
            so, the link kept; a device or FIFO directly). An empty path, a folder, a
            missing or unwritable folder and an existing file without write permission
            (``is read-only``, whoever runs udviz) are refused.
        runs : sequence of int, optional
            One or two different 0-based runs (a list or tuple of indices in range, not a
            single int nor a mapping): the main one and a ghost.
        dark_mode : bool
            Viser's dark theme (True or False only).

        Returns
        -------
        str
            The HTML.

        Raises
        ------
        ValueError
            For a bad ``path``, ``runs`` or ``dark_mode``, before anything is drawn.
        """
        import viser

        from udviz._files import check_writable, write_text

        dark_mode = check_bool("dark_mode", dark_mode)
        if path is not None:
            check_writable(path, what="HTML replay")
        n = len(self.labels)
        if runs is not None:
            if isinstance(runs, str | bytes) or not isinstance(runs, Sequence | np.ndarray):
                raise ValueError(f"runs must be a sequence of one or two different run "
                                 f"indices in 0..{n - 1}, got {runs!r} "
                                 f"({type(runs).__name__})")
            chosen = list(runs)
        elif getattr(self, "ghost", None) is not None:
            chosen = [self.main, self.ghost]
        else:
            chosen = list(range(min(2, len(self.labels))))
        for r in chosen:
            check_int("runs", r, minimum=0, maximum=n - 1)
        if not 1 <= len(chosen) <= 2 or len(set(chosen)) != len(chosen):
            raise ValueError(f"runs must name one or two different runs, got {chosen}")
        with quiet():
            server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        try:
            rec = self._view(chosen[0], chosen[1] if len(chosen) > 1 else None)
            rec._draw(server)
            serializer = server.get_scene_serializer()
            steps = np.diff(self.times, append=self.times[-1] + 1.0 / self.fps)
            for frame, step in enumerate(steps):  # played in simulated time
                rec._apply(frame)
                serializer.insert_sleep(float(step))
            html = serializer.as_html(dark_mode=dark_mode)
        finally:
            with quiet():
                server.stop()
        if path is not None:
            write_text(path, html, what="HTML replay")
        return html

