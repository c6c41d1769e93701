"""The notebooks run top to bottom in a fresh kernel, and their two forms agree.

Each notebook is a jupytext pair: ``notebooks/NAME.py`` (percent format, what diffs show)
and ``notebooks/NAME.ipynb`` (committed without outputs).
"""

import json
import time

import pytest

from conftest import ROOT

NOTEBOOKS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.py"))


def test_the_five_notebooks_are_there():
    assert [p.stem for p in NOTEBOOKS] == ["01_uniform_designs", "02_helicopter_pid",
                                           "03_quadrotor_backstepping",
                                           "04_your_own_problem", "05_robust_tuning"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_pair_is_in_sync_and_has_no_outputs(path):
    jupytext = pytest.importorskip("jupytext")
    ipynb = path.with_suffix(".ipynb")
    assert ipynb.exists(), f"{ipynb.name} is missing: run jupytext --sync {path.name}"
    stored = json.loads(ipynb.read_text())
    assert all(not c.get("outputs") and not c.get("execution_count")
               for c in stored["cells"] if c["cell_type"] == "code"), "outputs are committed"
    from_py = jupytext.read(path)
    assert [(c.cell_type, c.source) for c in from_py.cells] == \
        [(c["cell_type"], "".join(c["source"])) for c in stored["cells"]], \
        f"{ipynb.name} and {path.name} differ: run jupytext --sync {path.name}"


@pytest.mark.timeout(300)
@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_top_to_bottom_with_plots(path, tmp_path):
    jupytext = pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    nb = jupytext.read(path)
    client = nbclient.NotebookClient(nb, timeout=240, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    t0 = time.monotonic()
    client.execute()
    print(f"{path.name}: {time.monotonic() - t0:.1f} s")
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"]
    # HoloViews with bokeh renders inline: its plots arrive as HTML with a bokeh document.
    html = [o["data"]["text/html"] for o in outputs
            if o.get("output_type") in ("display_data", "execute_result")
            and "text/html" in o.get("data", {})]
    assert any("bokeh" in h.lower() for h in html), "no inline bokeh plot"
