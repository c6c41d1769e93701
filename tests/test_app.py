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


def test_dashboard_page_is_served_with_the_helicopter_loaded():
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
        assert "<title>udviz: tune controller gains by simulation</title>" in html
        # The content travels over the websocket: pull the session's document.
        import html as html_lib

        import panel  # registers Panel's models for the client
        import panel.models.tabulator  # noqa: F401
        from bokeh.client import pull_session

        with pull_session(url=f"http://127.0.0.1:{port}/tune") as session:
            models = list(session.document.models)
            text = " ".join(html_lib.unescape(t) for m in models
                            if isinstance(t := getattr(m, "text", None), str))
            values = {getattr(m, "title", None): getattr(m, "value", None) for m in models}
        assert "Gain ranges" in text and "ready" in text
        from udviz import __version__

        assert f"udviz {__version__}" in text  # the header
        assert "Uncertainty" in text and "Tick plant parameters" in text
        assert values.get("Plant variants (samples)") == 16
        assert values.get("Aggregate over the variants") == "worst"
        assert values.get("Problem") == "helicopter"
        assert values.get("n (UD runs)") == 301
        assert values.get("k_ele_i min") == 0 and values.get("max V/(rad s)") in (30, 6)
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_the_server_freezes_what_it_imported_once():
    import ast

    # in a process of its own: a frozen object is never collected
    code = (
        "import gc, numpy as np\n"
        "from udviz.app.dashboard import freeze_imports\n"
        "from udviz.problems import problem_spec\n"
        "freeze_imports(); frozen = gc.get_freeze_count()\n"
        "freeze_imports(); again = gc.get_freeze_count()\n"
        "gc.collect(); before = len(gc.get_objects())\n"
        "p = problem_spec('helicopter').make()\n"
        "p.evaluate(p.space.scale(np.full((1, p.space.s), 0.5)))\n"
        "gc.collect(); print(frozen, again, len(gc.get_objects()) - before)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300, cwd=ROOT, check=True).stdout.split()
    frozen, again, grown = (int(x) for x in out)
    assert frozen > 100_000 and again == frozen  # once per process
    # the simulator's runtime (some 49,000 objects) was loaded, and frozen, before
    assert grown < 5_000
    # the served script freezes before it builds the first session's app
    body = ast.parse((ROOT / "apps" / "tune.py").read_text()).body
    calls = [k for k, node in enumerate(body) if isinstance(node, ast.Expr)
             and isinstance(node.value, ast.Call)
             and getattr(node.value.func, "id", None) == "freeze_imports"]
    builds = [k for k, node in enumerate(body) if "TuneApp()" in ast.unparse(node)]
    assert len(calls) == 1 and builds and calls[0] < builds[0]
