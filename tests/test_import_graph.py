"""No import cycle inside ``drlhf_algos``, ``risky_envs`` or ``bench/``: every import statement counts, inside
functions too. ``bench/`` scripts import each other by bare name (the script's folder is on ``sys.path``)."""

from __future__ import annotations

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGES = ("drlhf_algos", "risky_envs")
SCRIPTS = "bench"


def _module_name(path: pathlib.Path) -> str:
    if path.parent == ROOT / SCRIPTS:
        return path.stem
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: pathlib.Path, modules: set[str]) -> set[str]:
    """Modules of the package that ``path`` imports (``from pkg import sub`` counts as importing ``pkg.sub``)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{alias.name}" for alias in node.names)
    return {m for m in found if m in modules and m != name}


def import_graph(folder: str = "drlhf_algos") -> dict[str, set[str]]:
    """Module -> the modules of ``folder`` (a package, or the ``bench/`` scripts) it imports."""
    paths = list((ROOT / folder).rglob("*.py") if folder != SCRIPTS else (ROOT / folder).glob("*.py"))
    modules = {_module_name(p) for p in paths}
    return {_module_name(p): _imports(p, modules) for p in paths}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a list of modules (first = last), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt) :] + [nxt]
            if nxt not in state and (cycle := visit(nxt)):
                return cycle
        state[node] = 2
        path.pop()
        return None

    for start in sorted(graph):
        if start not in state and (cycle := visit(start)):
            return cycle
    return None


def test_the_cycle_finder_finds_a_cycle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_the_graph_sees_relative_lazy_and_from_imports():
    graph = import_graph()
    assert "drlhf_algos.offline.config" in graph["drlhf_algos.offline.build"]  # from .config import ...
    assert "drlhf_algos.benchmark.report" in graph["drlhf_algos.cli"]  # imported inside a function
    assert "drlhf_algos.methods" not in {m.rpartition(".")[0] for m in graph["drlhf_algos.benchmark.registry"]}


def test_the_graph_sees_risky_envs_and_the_bench_scripts():
    assert "risky_envs.datasets.seeds" in import_graph("risky_envs")["risky_envs.datasets.reference"]
    bench = import_graph(SCRIPTS)
    assert bench and all("." not in name for name in bench)
    assert "corl_style" in bench.get("offline_update_rate", {"corl_style"})  # imported by bare name


@pytest.mark.parametrize("folder", [*PACKAGES, SCRIPTS])
def test_no_import_cycle(folder):
    assert find_cycle(import_graph(folder)) is None


def test_importing_the_harness_imports_no_method():
    import subprocess
    import sys

    code = (
        "import sys, drlhf_algos.benchmark, drlhf_algos.cli;"
        "print([m for m in sys.modules if m.startswith('drlhf_algos.methods')])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"
