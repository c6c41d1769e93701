import socket
import subprocess
import sys
import time
import urllib.request

from conftest import ROOT


def free_port():
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_placeholder_page_is_served():
    port = free_port()
    cmd = [sys.executable, "-m", "panel", "serve", str(ROOT / "apps" / "tune.py"),
           "--address", "127.0.0.1", "--port", str(port),
           f"--allow-websocket-origin=127.0.0.1:{port}"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 60
        html = None
        while time.monotonic() < deadline and html is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/tune", timeout=10) as r:
                    assert r.status == 200
                    html = r.read().decode()
            except OSError:
                time.sleep(0.5)
        assert html is not None, "panel serve did not answer within 60 s"
        assert "<title>udviz: tune</title>" in html
        # The content travels over the websocket: pull the session's document.
        import html as html_lib

        import panel  # noqa: F401  (registers Panel's models for the client)
        from bokeh.client import pull_session

        with pull_session(url=f"http://127.0.0.1:{port}/tune") as session:
            text = " ".join(html_lib.unescape(getattr(m, "text", "") or "")
                            for m in session.document.models)
        assert "under construction" in text
        assert "helicopter" in text
    finally:
        proc.terminate()
        proc.wait(timeout=20)
