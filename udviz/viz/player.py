"""The live player: a :class:`~udviz.viz.Replay` on a viser server, with playback controls.

:class:`Player` is the part of :class:`~udviz.viz.Replay` that puts it on a server
(:meth:`~Player.show`), plays it in a background thread, answers viser's panel (play /
pause, time, speed, which run and a ghosted second run) and takes it off again
(:meth:`~Player.close`). One replay is on a server at a time; showing another replaces it.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import viser


__all__ = ["Player"]

# Showing and closing replays on the shared server, one session at a time.
_SHOW_LOCK = threading.RLock()


class Player:
    """Live playback of a replay on a viser server (mixed into :class:`~udviz.viz.Replay`).

    The replay supplies the runs and frames (``traj``, ``labels``, ``fps``, ``times``,
    ``main``, ``ghost``, ``frame``) and draws the scene (``_draw``, ``_build``,
    ``_unbuild``, ``_apply``); the player keeps the server, the panel's controls and the
    playback thread.
    """

    def _init_player(self) -> None:
        """The player's state when off any server."""
        self.playing = False
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.server: viser.ViserServer | None = None

    def show(self, server: viser.ViserServer | None = None) -> int:
        """Put the replay on a viser server (default :func:`udviz.viz.get_server`).

        Replaces what the server showed, adds playback controls to viser's panel (play /
        pause, time, speed, which run and a ghosted second run) and returns the port.

        Parameters
        ----------
        server : viser.ViserServer, optional
            Where to show it.

        Returns
        -------
        int
            The server's port.
        """
        from udviz.viz.server import get_server

        with _SHOW_LOCK:
            return self._show(server if server is not None else get_server())

    def _show(self, server: viser.ViserServer) -> int:
        self.close()
        previous = getattr(server, "_udviz_replay", None)
        if previous is not None and previous is not self:
            previous.close()  # one replay per server: the new one replaces it
        server._udviz_replay = self
        self.server = server
        server.scene.reset()
        server.gui.reset()
        self._draw(server)
        gui = server.gui
        with gui.add_folder("Replay"):
            self._play = gui.add_button("Play", icon=None)
            self._time = gui.add_slider("Time (s)", min=0.0, max=float(self.times[-1]),
                                        step=float(self.times[1] - self.times[0])
                                        if len(self.times) > 1 else 1.0,
                                        initial_value=0.0)
            self._speed = gui.add_dropdown("Speed", ("0.25x", "0.5x", "1x", "2x", "4x"),
                                           initial_value="1x")
            self._run_pick = gui.add_dropdown("Run", tuple(self.labels),
                                              initial_value=self.labels[self.main])
            self._ghost_pick = gui.add_dropdown(
                "Ghost", ("none", *self.labels),
                initial_value="none" if self.ghost is None else self.labels[self.ghost])
            self._info = gui.add_markdown(self._caption())
        self._play.on_click(lambda _: self.toggle())
        self._time.on_update(lambda e: self._seek(e.target.value))
        self._run_pick.on_update(lambda e: self._pick(e.target.value, ghost=False))
        self._ghost_pick.on_update(lambda e: self._pick(e.target.value, ghost=True))
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="udviz-replay", daemon=True)
        self._thread.start()
        return server.get_port()

    def _caption(self) -> str:
        ghost = f", ghost: {self.labels[self.ghost]}" if self.ghost is not None else ""
        return f"**{self.labels[self.main]}**{ghost}, {self.times[-1]:.1f} s"

    def _seek(self, t: float) -> None:
        with self._lock:
            self.frame = int(np.argmin(np.abs(self.times - t)))  # the nearest frame
            self._apply(self.frame)

    def _need_viewer(self) -> None:
        if self.server is None:
            raise RuntimeError("the replay is not on a viewer: call show() first")

    def _pick(self, label: str, ghost: bool) -> None:
        self._need_viewer()
        with self._lock:
            root = "/ghost" if ghost else "/main"
            self._unbuild(root)
            if ghost:
                self.ghost = None if label == "none" else self.labels.index(label)
            else:
                self.main = self.labels.index(label)
            run = self.ghost if ghost else self.main
            if run is not None:
                self._build(self.server.scene, run, root, ghost=ghost)
            self._apply(self.frame)
            self._info.content = self._caption()

    def toggle(self) -> None:
        """Play or pause (on the viewer :meth:`show` put it on)."""
        self._need_viewer()
        self.playing = not self.playing
        self._play.label = "Pause" if self.playing else "Play"

    def _loop(self) -> None:
        last = time.monotonic()
        while not self._stop.wait(1.0 / self.fps):
            now = time.monotonic()
            if self.playing:
                speed = float(self._speed.value.rstrip("x"))
                t = float(self._time.value) + speed * (now - last)
                self._time.value = t if t <= self.times[-1] else 0.0  # loops
            last = now

    def close(self) -> None:
        """Stop playback and take the replay off its server (the server keeps running)."""
        with _SHOW_LOCK:
            self._close()

    def _close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            if not self._thread.is_alive():
                self._thread = None
        if self.server is not None:
            if getattr(self.server, "_udviz_replay", None) is self:
                self.server._udviz_replay = None
                self.server.scene.reset()
                self.server.gui.reset()
            self.server = None
        self._handles, self._roots = {}, {}
        self.playing = False
