"""The layers of hansen_core (docs/ARCHITECTURE.md): imports only downward, no cycle, no UI.

The import graph is read from the source with :mod:`ast`, imports inside functions
included, so a cycle hidden in a function body fails here too.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

CORE = Path(__file__).resolve().parent.parent / "hansen_core"

#: The layers, bottom first; a module may import only modules of lower layers.
LAYERS = [
    ["errors"], ["_validate", "_jit", "_threads"], ["lti"], ["nonlinear"], ["model", "controller"], ["kernels"],
    ["loop"], ["factors"], ["data"], ["experiment", "noise", "coprimeness"], ["youla"], ["problems", "diagnostics"], ["pem", "indirect", "twostage"], ["estimators"],
    ["uncertainty", "starts"], ["optimizer"], ["multistart", "validation", "surface", "bootstrap", "summary"],
    ["identify", "figures"],
    ["study", "io", "report"], ["warmup", "cli"], ["__init__"], ["__main__"],
]
LAYER = {name: i for i, names in enumerate(LAYERS) for name in names}


def _imports(path: Path) -> set[str]:
    """The hansen_core modules ``path`` imports, wherever the import statement stands."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            if node.level == 1:  # from .x import y / from . import x
                if node.module:
                    found.add(node.module.split(".")[0])
                else:
                    found.update(a.name for a in node.names)
            elif node.module and node.module.split(".")[0] == "hansen_core":
                parts = node.module.split(".")
                found.update([parts[1]] if len(parts) > 1 else [a.name for a in node.names])
        elif isinstance(node, ast.Import):
            found.update(a.name.split(".")[1] for a in node.names
                         if a.name.startswith("hansen_core."))
    return found


GRAPH = {p.stem: _imports(p) for p in sorted(CORE.glob("*.py"))}


def test_every_module_has_a_layer():
    assert set(GRAPH) == set(LAYER), set(GRAPH) ^ set(LAYER)


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_imports_go_only_downward(module):
    # __main__ may import the package's cli; __init__ re-exports everything below it
    upward = {m for m in GRAPH[module] if m in LAYER and LAYER[m] >= LAYER[module]}
    assert not upward, f"{module} (layer {LAYER[module]}) imports {sorted(upward)} from its own layer or above"


def test_no_import_cycle():
    # Independent of the layer table: depth-first search for a back edge.
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(GRAPH.get(node, ())):
            if nxt == "__init__" or nxt not in GRAPH:
                continue
            if state.get(nxt) == 1:
                raise AssertionError("import cycle: " + " → ".join(path + [node, nxt]))
            if nxt not in state:
                visit(nxt, path + [node])
        state[node] = 2

    for module in GRAPH:
        if module not in state:
            visit(module, [])


def test_the_cycle_detector_finds_a_planted_cycle(monkeypatch):
    # The test above can fail: plant lti → experiment → lti.
    monkeypatch.setitem(GRAPH, "lti", GRAPH["lti"] | {"experiment"})
    with pytest.raises(AssertionError, match="import cycle"):
        test_no_import_cycle()


#: The presentation module, the one figure source of the dashboard and the report, draws with
#: plotly; the numerical layers import no UI, and nothing imports streamlit or the app.
UI_ALLOWED = {"figures": {"plotly"}}


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_no_user_interface_import(module):
    tree = ast.parse((CORE / f"{module}.py").read_text(encoding="utf-8"))
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree)
              if isinstance(n, ast.ImportFrom) and n.module and n.level == 0}
    ui = {"streamlit", "plotly", "matplotlib", "hansen_app"} - UI_ALLOWED.get(module, set())
    assert not names & ui, names


def _top_level_imports(module: str) -> set[str]:
    """The hansen_core modules ``module`` imports when it is loaded (not inside a function)."""
    tree = ast.parse((CORE / f"{module}.py").read_text(encoding="utf-8"))
    found = set()
    for node in tree.body:
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            found.update([node.module.split(".")[0]] if node.module else [a.name for a in node.names])
    return found & set(GRAPH)


def test_only_functions_import_the_figure_module():
    """``import hansen_core`` and the command line's start load no plotly: no module imports
    hansen_core.figures at its top, only inside the functions that draw (the report's)."""
    assert not [m for m in GRAPH if "figures" in _top_level_imports(m)]
    assert "figures" in GRAPH["report"]  # the report draws with it, from inside its functions


def test_importing_the_library_and_the_cli_loads_no_plotly():
    import subprocess
    import sys

    code = ("import sys, hansen_core, hansen_core.cli, hansen_core.report\n"
            "print(sorted(m for m in ('plotly', 'streamlit') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=str(CORE.parent))
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout


def test_tools_import_nothing_from_tests():
    root = CORE.parent / "tools"
    for path in root.glob("*.py"):
        text = path.read_text(encoding="utf-8")
        tree = ast.parse(text)
        mods = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        mods |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
        assert not any(m == "tests" or m.startswith("tests.") for m in mods), path
        assert '"tests"' not in text and "'tests'" not in text, f"{path} puts tests/ on its path"


def test_a_first_page_imports_neither_pandas_nor_scipy_linalg_nor_numba():
    """pandas (0.3 s) and scipy.linalg (0.15–0.3 s) are imported where they are used, and
    numba (0.15–0.25 s) on the first run of the sample loop (hansen_core._jit), so that a
    cold server's first page (the Overview) does not wait for them (benchmarks/README.md,
    cold start). One import at the top of a module undoes that."""
    import subprocess
    import sys

    first_page = ["hansen_core", "hansen_app.state", "hansen_app.compute", "hansen_app.display",
                  "hansen_app.sidebar", "hansen_app.memory", "hansen_app.figures", "hansen_app.diagrams",
                  "hansen_app.lessons", "hansen_app.widgets"]
    code = (f"import sys\nfor m in {first_page!r}: __import__(m)\n"
            "print(sorted(m for m in ('pandas', 'scipy.linalg', 'numba') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         cwd=str(Path(__file__).resolve().parent.parent))
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", out.stdout
