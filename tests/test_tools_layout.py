"""The layout of tools/ (docs/ARCHITECTURE.md, "The tools' rooms"): no import cycle among its
modules, and no room imports a room above it.

Static: the import graph is read with ast from the source, so nothing is imported or run. An edge
is any ``import``/``from ... import`` of a tools module anywhere in a file (module level or inside
a function: a lazy import is still a dependency) and any ``"tools.x.y"`` / ``"tools.x.y:func"``
string naming a tools module (the command tables dispatch through importlib).
"""
from __future__ import annotations

import ast
from pathlib import Path

TOOLS = Path(__file__).resolve().parents[1] / "tools"

# rooms from the top down; a room may import itself and the rooms after it, never one before it
LAYERS = ("cli", "benchmarks", "calibration", "analysis", "run", "design", "build")


def _modules() -> dict[str, Path]:
    mods = {}
    for p in sorted(TOOLS.rglob("*.py")):
        parts = list(p.relative_to(TOOLS.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        mods[".".join(parts)] = p
    return mods


def _resolve(name: str, mods) -> str | None:
    while name and name not in mods:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> dict[str, set[str]]:
    """tools module -> the tools modules it imports (or names for importlib)."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    base = ".".join(up + ([base] if base else []))
                names = [base] + [f"{base}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Constant) and isinstance(node.value, str) \
                    and node.value.startswith("tools.") and " " not in node.value:
                names = [node.value.partition(":")[0]]
            for name in names:
                target = _resolve(name, mods)
                # importing tools.a.b runs tools/__init__ and tools/a/__init__ too; those are
                # docstrings only (checked below), so the edge goes to the module itself
                if target and target != mod and target != "tools":
                    graph[mod].add(target)
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def _room(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_no_import_cycle_in_tools():
    assert find_cycles(import_graph()) == []


def test_cycle_finder_sees_a_cycle():
    # the shape of the old cycle: launcher -> experiments -> demo -> launcher
    g = {"l": {"e"}, "e": {"d"}, "d": {"l", "r"}, "r": set()}
    assert find_cycles(g) == [["d", "e", "l"]]


def test_no_flat_modules_and_known_rooms():
    flat = sorted(p.name for p in TOOLS.glob("*.py") if p.name != "__init__.py")
    assert flat == [], f"tools/ holds rooms only; put {flat} into one of {LAYERS}"
    rooms = sorted(p.name for p in TOOLS.iterdir() if (p / "__init__.py").exists())
    assert rooms == sorted(LAYERS)


def test_package_inits_import_nothing():
    for init in [TOOLS / "__init__.py", *TOOLS.glob("*/__init__.py")]:
        tree = ast.parse(init.read_text())
        assert not [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))], init


def test_rooms_import_only_downwards():
    bad = []
    for mod, targets in import_graph().items():
        for t in targets:
            a, b = _room(mod), _room(t)
            if a != b and LAYERS.index(b) < LAYERS.index(a):
                bad.append(f"{mod} -> {t}")
    assert bad == [], "a room imports a room above it (LAYERS): " + ", ".join(sorted(bad))


def test_analysis_imports_neither_launcher_nor_demo():
    g = import_graph()
    for mod in (m for m in g if m.startswith("tools.analysis.")):
        assert not {"tools.run.launcher", "tools.cli.demo", "tools.cli.bench"} & g[mod], mod
