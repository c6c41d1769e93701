"""The layers: the simulator layer imports nothing above it, function bodies included."""

import ast
from pathlib import Path

import pytest

import udviz

ROOT = Path(udviz.__file__).parent
LOW_LAYER = [ROOT / "metrics.py", ROOT / "plants.py", ROOT / "control.py",
             *sorted((ROOT / "sim").glob("*.py"))]
ABOVE = ("udviz.problems", "udviz.search", "udviz.app", "udviz.viz", "udviz.cli")


def imported_modules(path: Path) -> set[str]:
    """Every module a file imports, at the top or inside any function or class."""
    names = set()
    tree = ast.parse(path.read_text(), filename=str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the file's package
                pkg = path.relative_to(ROOT.parent).with_suffix("").parts[:-node.level]
                base = ".".join([*pkg, base] if base else pkg)
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)
    return names


@pytest.mark.parametrize("path", LOW_LAYER, ids=lambda p: p.name)
def test_simulator_layer_imports_nothing_above_it(path):
    bad = sorted(m for m in imported_modules(path)
                 if m == "udviz" or m.startswith(ABOVE))
    assert not bad, f"{path.name} imports {bad}"


def test_the_check_sees_imports_in_function_bodies(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("def g():\n    from udviz.problems import helicopter_pid\n")
    assert "udviz.problems" in imported_modules(f)


def test_numpy_integrator_lives_beside_the_compiled_one():
    from udviz.sim import simulate_metrics, simulate_rhs

    assert simulate_rhs.__module__.startswith("udviz.sim.")
    assert simulate_metrics.__module__.startswith("udviz.sim.")
