"""The package's layout: no import circle among its modules, and reading a scenario
loads no compiled kernel (docs: README's layout)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "src" / "millsim"


def _modules() -> dict[str, Path]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = p.relative_to(ROOT.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _imports(path: Path, mods: dict[str, Path], lazy: bool) -> tuple[set[str], set[str]]:
    """(millsim modules, other top-level packages) that ``path`` imports: at module level,
    and with ``lazy`` inside functions too; never under ``if TYPE_CHECKING``."""
    inner, outer = set(), set()

    def visit(nodes, top):
        for node in nodes:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                visit(node.orelse, top)
                continue
            if isinstance(node, ast.Import):
                for a in node.names:
                    (inner if a.name.startswith("millsim") else outer).add(a.name)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                if node.module.startswith("millsim"):
                    for a in node.names:
                        sub = f"{node.module}.{a.name}"
                        inner.add(sub if sub in mods else node.module)
                else:
                    outer.add(node.module.split(".")[0])
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                if lazy or isinstance(node, ast.ClassDef):
                    visit(node.body, False)
                continue
            for field in ("body", "orelse", "finalbody", "handlers"):
                visit(getattr(node, field, []) or [], top)

    visit(ast.parse(path.read_text()).body, True)
    return {m for m in inner if m in mods}, outer


def test_no_import_circle():
    """Every import counted, the ones inside functions too: the modules form layers
    (a circle would be a tangle of who owns what, and an import-order hazard)."""
    mods = _modules()
    graph = {m: _imports(p, mods, lazy=True)[0] - {m} for m, p in mods.items()}
    # the package's own __init__ wires the layers together (Simulation.mill_setup), and
    # every submodule's import runs it first: it is the root, not a layer
    graph.pop("millsim")
    for deps in graph.values():
        deps.discard("millsim")
    state: dict[str, int] = {}
    path: list[str] = []

    def walk(m):
        state[m] = 1
        path.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                raise AssertionError("import circle: " + " -> ".join(path[path.index(d) :] + [d]))
            if d not in state:
                walk(d)
        path.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            walk(m)


def test_reading_a_scenario_loads_no_kernel():
    """The scenario package's modules, and all they import (inside functions too),
    import neither Numba nor a module that does: a scenario is read and checked,
    explicit particles' overlaps included, before any kernel is loaded."""
    mods = _modules()
    seen: set[str] = set()
    todo = [m for m in mods if m == "millsim.scenario" or m.startswith("millsim.scenario.")]
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        inner, outer = _imports(mods[m], mods, lazy=True)
        assert "numba" not in outer, f"{m} imports numba"
        todo += [d for d in inner if d != "millsim"]
    assert "millsim.scenario.spec" in seen and not any(
        m.startswith(("millsim.engine", "millsim.contact")) for m in seen
    ), sorted(seen)


def test_the_engine_imports_nothing_above_it():
    """The engine and the contact package import neither the mill, breakage (but its
    spec, which the scenario reads), the viewers nor the sweeps, not even inside a
    function: what they need of the layers above reaches them through ``millsim``'s
    own wiring (``Simulation.mill_setup``, ``mill_observer_type``,
    ``breakage_observer_type``)."""
    mods = _modules()
    above = ("millsim.mill", "millsim.breakage", "millsim.viz", "millsim.sweep")
    for m, p in mods.items():
        if m.startswith(("millsim.engine", "millsim.contact")):
            deps = _imports(p, mods, lazy=True)[0]
            bad = {d for d in deps if d.startswith(above) and d != "millsim.breakage.spec"}
            assert not bad, f"{m} imports {sorted(bad)}"
