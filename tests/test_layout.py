"""The package's layout (docs/architecture.md): no import circle among its modules,
type-only and function-level imports counted; the engine imports no layer above it;
io nothing of the engine but its records and API; reading a scenario loads no
compiled kernel; no class over 450 lines, no function over 150."""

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


def _imports(
    path: Path, mods: dict[str, Path], lazy: bool, typing: bool = True
) -> tuple[set[str], set[str]]:
    """(millsim modules, other top-level packages) that ``path`` imports: at module level,
    with ``lazy`` inside functions too, with ``typing`` under ``if TYPE_CHECKING`` too."""
    inner, outer = set(), set()

    def visit(nodes, top):
        for node in nodes:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                visit((node.body if typing else []) + node.orelse, top)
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
    """Every import counted, type-only ones and the ones inside functions too: the
    modules form layers (a circle would be a tangle of who owns what, and an
    import-order hazard)."""
    mods = _modules()
    graph = {m: _imports(p, mods, lazy=True)[0] - {m} for m, p in mods.items()}
    # the package's own __init__ registers the plug-ins with the engine, and every
    # submodule's import runs it first: it is the root, not a layer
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
        inner, outer = _imports(mods[m], mods, lazy=True, typing=False)
        assert "numba" not in outer, f"{m} imports numba"
        todo += [d for d in inner if d != "millsim"]
    assert "millsim.scenario.spec" in seen and not any(
        m.startswith(("millsim.engine", "millsim.contact")) for m in seen
    ), sorted(seen)


def test_the_engine_imports_nothing_above_it():
    """The engine and the contact package import neither io, the run, the mill,
    breakage, the viewers nor the sweeps, not even inside a function or for a type: the
    layers above join it through its plug-in API (``engine.plugins``, registered by
    ``millsim``)."""
    mods = _modules()
    above = (
        "millsim.io",
        "millsim.runner",
        "millsim.mill",
        "millsim.breakage",
        "millsim.viz",
        "millsim.sweep",
        "millsim.results",
        "millsim.cli",
    )
    for m, p in mods.items():
        if m.startswith(("millsim.engine", "millsim.contact")):
            deps = _imports(p, mods, lazy=True)[0]
            bad = {d for d in deps if d.startswith(above)}
            assert not bad, f"{m} imports {sorted(bad)}"


# The packages' layers, lowest first (docs/architecture.md): a package imports only
# those of lower layers (and the package's leaf modules: errors, config, geometry, ...)
LAYERS = {
    "scenario": 0,
    "contact": 1,
    "engine": 2,
    "io": 3,
    "mill": 4,
    "breakage": 4,
    "runner": 5,
    "pbm": 5,
    "viz": 6,
    "sweep": 7,
    "cli": 8,
}


def test_the_packages_form_the_layers_of_the_docs():
    """Every import between two of the packages (type-only and function-level ones
    too) runs down the layers of docs/architecture.md."""
    mods = _modules()

    def package(m: str) -> str:
        return m.split(".")[1] if m.count(".") else ""

    bad = []
    for m, p in mods.items():
        for d in _imports(p, mods, lazy=True)[0]:
            a, b = package(m), package(d)
            if a in LAYERS and b in LAYERS and a != b and LAYERS[b] >= LAYERS[a]:
                bad.append(f"{m} -> {d}")
    assert not bad, bad


def test_io_takes_only_the_engines_records_and_api():
    """io writes and reads the engine's records (``engine.scene``, ``engine.records``)
    through its API (``engine.api``): no other engine module, and no layer above."""
    mods = _modules()
    allowed = ("millsim.engine.api", "millsim.engine.scene", "millsim.engine.records")
    for m, p in mods.items():
        if m.startswith("millsim.io"):
            deps = _imports(p, mods, lazy=True)[0]
            bad = {
                d
                for d in deps
                if d.startswith(("millsim.engine", "millsim.runner", "millsim.mill"))
                and d not in allowed
            }
            assert not bad, f"{m} imports {sorted(bad)}"


def _sizes():
    """(kind, qualified name, lines) of every class and function of the package."""
    for p in sorted(ROOT.rglob("*.py")):
        mod = ".".join(p.relative_to(ROOT.parent).with_suffix("").parts)

        def walk(nodes, prefix):
            for n in nodes:
                if isinstance(n, ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
                    kind = "class" if isinstance(n, ast.ClassDef) else "function"
                    yield kind, f"{prefix}.{n.name}", n.end_lineno - n.lineno + 1
                    yield from walk(n.body, f"{prefix}.{n.name}")

        yield from walk(ast.parse(p.read_text()).body, mod)


def test_no_class_over_450_lines_and_no_function_over_150():
    """A class of more than 450 lines does several jobs, a function of more than 150
    several steps: both are split (docstrings and comments count)."""
    limit = {"class": 450, "function": 150}
    over = [(k, name, n) for k, name, n in _sizes() if n > limit[k]]
    assert not over, over
