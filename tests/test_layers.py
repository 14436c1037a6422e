"""The layer order of docs/ARCHITECTURE.md, checked by walking every import in the tree.

Lazy imports (inside functions) count as much as module-level ones: a cycle through a
function body is still a cycle. `importlib.import_module("…")` with a literal string counts
too, so a handler table cannot hide an upward edge.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
OURS = ("control", "app", "worker")

# Lowest first. A module may import its own layer and any layer listed before it, never one
# after it. `app` and `worker` are siblings over `control`: neither may import the other.
LAYERS: list[str] = [
    "control",
    "worker.robot",
    "worker.analysis",
    "worker.sim",
    "worker.data",
    "worker.episode",
    "worker.demos",
    "worker.teleop",
    "worker.hardware",
    "worker.policy",
    "worker.evaluation",
    "worker.jobs",
    "worker",  # the worker's entry points: runner, loop, cli
]
SIBLINGS: dict[str, tuple[str, ...]] = {"app": ("control",)}  # layer -> what it may import

HEAVY = ("worker", "torch", "pybullet", "pinocchio", "pin", "viser")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def layer_of(module: str) -> str:
    """The longest declared layer that is a prefix of `module`."""
    best = ""
    for layer in [*LAYERS, *SIBLINGS]:
        if (module == layer or module.startswith(layer + ".")) and len(layer) > len(best):
            best = layer
    return best


def imports_of(path: Path, module: str) -> list[tuple[str, int]]:
    """Every (imported module, line) in the file, resolved to absolute names."""
    tree = ast.parse(path.read_text(), filename=str(path))
    is_pkg = path.name == "__init__.py"
    out: list[tuple[str, int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_pkg else 0)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((target, node.lineno))
            # `from worker.sim import env` imports the module worker.sim.env
            out += [(f"{target}.{a.name}", node.lineno) for a in node.names]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            out.append((node.args[0].value, node.lineno))
    return out


def our_modules() -> dict[str, Path]:
    mods = {}
    for top in OURS:
        for path in (ROOT / top).rglob("*.py"):
            mods[module_name(path)] = path
    return mods


def import_graph() -> dict[str, dict[str, int]]:
    """module -> {imported module of ours: line}, keeping only names that are modules."""
    mods = our_modules()
    graph: dict[str, dict[str, int]] = {}
    for mod, path in mods.items():
        edges: dict[str, int] = {}
        for target, line in imports_of(path, mod):
            if target.split(".")[0] not in OURS:
                continue
            while target and target not in mods:  # `from a.b import name` -> a.b
                target = target.rpartition(".")[0]
            if target and target != mod:
                edges.setdefault(target, line)
        graph[mod] = edges
    return graph


def upward_edges(graph: dict[str, dict[str, int]]) -> list[str]:
    bad = []
    for mod, edges in graph.items():
        src = layer_of(mod)
        for target, line in edges.items():
            dst = layer_of(target)
            if src in SIBLINGS:
                ok = dst == src or dst in SIBLINGS[src]
            elif dst in SIBLINGS:
                ok = False
            else:
                ok = LAYERS.index(dst) <= LAYERS.index(src)
            if not ok:
                bad.append(f"{mod}:{line} ({src}) imports {target} ({dst})")
    return sorted(bad)


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_every_module_has_a_layer():
    missing = sorted(m for m in our_modules() if not layer_of(m))
    assert missing == []


def test_no_upward_or_sideways_import():
    assert upward_edges(import_graph()) == []


def test_no_import_cycles_lazy_ones_included():
    assert cycles(import_graph()) == []


def test_checker_sees_an_added_upward_import(tmp_path, monkeypatch):
    """The checker itself: a lazy upward import planted in a copy of a low module is found."""
    graph = import_graph()
    planted = dict(graph)
    planted["worker.robot.kinematics"] = {**graph["worker.robot.kinematics"], "worker.sim.env": 1}
    assert any("worker.robot.kinematics:1" in e for e in upward_edges(planted))
    planted["control.queue"] = {**graph["control.queue"], "app.main": 7}
    assert any("control.queue:7" in e for e in upward_edges(planted))
    planted["worker.sim.env"] = {**graph["worker.sim.env"], "worker.sim.scene": 1}
    planted["worker.sim.scene"] = {**graph["worker.sim.scene"], "worker.sim.env": 2}
    assert any({"worker.sim.env", "worker.sim.scene"} <= set(c) for c in cycles(planted))
    src = "def f():\n    from worker.sim import env\n    import importlib\n"
    src += "    importlib.import_module('worker.jobs.datasets')\n"
    f = tmp_path / "probe.py"
    f.write_text(src)
    found = {t for t, _ in imports_of(f, "worker.robot.probe")}
    assert {"worker.sim.env", "worker.jobs.datasets"} <= found


def test_web_app_imports_no_worker_or_heavy_stack():
    code = (
        "import sys, app.main; app.main.create_app; "
        f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r}); print(bad)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert out.stdout.strip() == "[]"


def test_api_job_kinds_equal_worker_handlers():
    from control.job_kinds import JOB_KINDS
    from worker.runner import HANDLERS

    assert set(HANDLERS) == set(JOB_KINDS)


@pytest.mark.parametrize("kind", ["generate_demos", "evaluate", "train_policy"])
def test_worker_handler_resolves(kind):
    from worker.runner import resolve

    assert callable(resolve(kind))
