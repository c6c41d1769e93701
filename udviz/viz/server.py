"""The process's one viser server: started on first use, on 127.0.0.1, stopped cleanly.

viser moves to the next free port when the one asked for is taken, so the port is always
read back from the server (:func:`viewer_url`).
"""

from __future__ import annotations

import atexit
import contextlib
import io
import threading
from collections.abc import Iterator
from typing import TYPE_CHECKING

from udviz._validation import check_int

if TYPE_CHECKING:
    import viser

__all__ = ["DEFAULT_PORT", "get_server", "quiet", "stop_server", "viewer_url"]

#: The port asked for first (viser's own default); the next free one is used when taken.
DEFAULT_PORT = 8080

_lock = threading.Lock()
_server = None


def get_server(port: int | None = None, host: str = "127.0.0.1") -> viser.ViserServer:
    """The process's :class:`viser.ViserServer`, started on first call.

    Parameters
    ----------
    port : int, optional
        The port to ask for on the first call (default :data:`DEFAULT_PORT`; viser takes
        the next free one if it is in use); later calls return the running server
        whatever they ask.
    host : str
        Where to bind; 127.0.0.1 unless you mean to serve other machines.

    Returns
    -------
    viser.ViserServer
        The running server; :func:`viewer_url` says where it is.
    """
    global _server
    port = check_int("port", DEFAULT_PORT if port is None else port, minimum=0,
                     maximum=65535)
    with _lock:
        if _server is None:
            import viser

            with quiet():
                _server = viser.ViserServer(host=host, port=port, verbose=False)
        return _server


def viewer_url() -> str | None:
    """Address of the running viewer (None when no server is running)."""
    server = _server
    if server is None:
        return None
    return f"http://{server.get_host()}:{server.get_port()}/"


def stop_server() -> None:
    """Stop the server if one runs (a later :func:`get_server` starts a new one)."""
    global _server
    with _lock:
        server, _server = _server, None
    if server is not None:
        replay = getattr(server, "_udviz_replay", None)
        if replay is not None:
            replay.close()
        with quiet():
            server.stop()


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Keep viser's start and stop banners off stdout (they say nothing the caller needs)."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


atexit.register(stop_server)
