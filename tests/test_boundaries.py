"""Data flows one way: rf_render never imports sim; datasets never imports sim, rf_render or
learning; learning never imports sim or rf_render; and no module of rfworld imports itself back
through others."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

CASES = {
    "rfworld.rf_render": ("rfworld.sim", "mujoco", "dm_control", "torch"),
    "rfworld.datasets": (
        "rfworld.sim",
        "rfworld.rf_render",
        "rfworld.learning",
        "mujoco",
        "warp",
        "dm_control",
    ),
    "rfworld.learning": ("rfworld.sim", "rfworld.rf_render", "mujoco", "warp", "dm_control"),
    "rfworld.sim": ("rfworld.rf_render", "rfworld.learning", "warp", "torch"),
}


@pytest.mark.parametrize("package", sorted(CASES))
def test_package_does_not_import_upstream_or_downstream_stages(package):
    code = (
        f"import sys, {package}\n"
        f"bad = [m for m in {CASES[package]!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"{package} imports {out.stdout.strip()}"


def _import_graph() -> dict[str, set[str]]:
    """{module: the rfworld modules it imports}, over every import statement of the package,
    those inside functions included; ``from package import module`` is an edge to the module."""
    root = Path(__file__).resolve().parents[1] / "rfworld"
    modules = {}
    for path in root.rglob("*.py"):
        parts = path.relative_to(root.parent).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph = {m: set() for m in modules}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("rfworld"):
                subs = {f"{node.module}.{a.name}" for a in node.names} & set(modules)
                graph[name] |= subs or ({node.module} & set(modules))
            elif isinstance(node, ast.Import):
                graph[name] |= {a.name for a in node.names} & set(modules)
    return graph


def test_no_module_imports_itself_back():
    """Depth-first search for a cycle in the import graph; the cycle, if any, is named."""
    graph = _import_graph()
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        path.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return path[path.index(n) :] + [n]
            if n not in state and (cycle := visit(n)):
                return cycle
        state[m] = 2
        path.pop()
        return None

    for m in sorted(graph):
        if m not in state:
            cycle = visit(m)
            assert cycle is None, " -> ".join(cycle)
    assert len(graph) > 50 and graph["rfworld.learning.tasks.pose"] >= {"rfworld.learning.train"}
