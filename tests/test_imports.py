"""Every module of the project imports on its own (each the first project module of its
process), and the project's import graph, function-level imports included, has no cycle."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("carformation_env", "baselines", "training", "benchmarks")


def _module_files() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = f.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f
    return out


MODULES = _module_files()

# Run in a subprocess per package: before each module, every project module is dropped from
# sys.modules, so the module is the first project module imported (third-party ones stay
# loaded: they are not part of the project's graph). An ImportError caused by a missing
# third-party module (an optional dependency) is reported with that module's name and the
# message; anything else is an error.
_IMPORTER = r"""
import importlib, json, sys, traceback
PACKAGES = {packages!r}


def missing(e):
    while e is not None:
        if isinstance(e, ModuleNotFoundError) and e.name:
            return None if e.name.split(".")[0] in PACKAGES else e.name
        e = e.__cause__ or e.__context__
    return None


for name in sys.argv[1:]:
    for m in [m for m in sys.modules if m.split(".")[0] in PACKAGES]:
        del sys.modules[m]
    try:
        importlib.import_module(name)
        res = {{"module": name, "status": "ok"}}
    except ImportError as e:
        dep = missing(e)
        res = {{"module": name, "status": "missing" if dep else "error",
                "detail": f"{{dep}} ({{e}})" if dep else traceback.format_exc()}}
    except Exception:
        res = {{"module": name, "status": "error", "detail": traceback.format_exc()}}
    print(json.dumps(res), flush=True)
"""


@pytest.fixture(scope="module")
def import_results() -> dict[str, dict]:
    results = {}
    code = _IMPORTER.format(packages=PACKAGES)
    for pkg in PACKAGES:
        names = [m for m in MODULES if m.split(".")[0] == pkg]
        proc = subprocess.run([sys.executable, "-c", code, *names], cwd=ROOT,
                              capture_output=True, text=True, timeout=600)
        for line in proc.stdout.splitlines():
            if line.startswith("{"):
                r = json.loads(line)
                results[r["module"]] = r
        missing = set(names) - set(results)
        assert not missing, f"the importer died before {sorted(missing)}: {proc.stderr[-2000:]}"
    return results


def test_every_package_has_modules():
    for pkg in PACKAGES:
        assert sum(m.split(".")[0] == pkg for m in MODULES) >= 2, pkg


@pytest.mark.parametrize("module", sorted(MODULES))
def test_module_imports_on_its_own(module, import_results):
    r = import_results[module]
    if r["status"] == "missing":
        pytest.skip(f"{module} needs the optional dependency {r['detail']}")
    assert r["status"] == "ok", f"import {module} failed:\n{r['detail']}"


def _imports(module: str, path: Path) -> set[str]:
    """The project modules ``module`` imports anywhere in its body (not under
    ``if TYPE_CHECKING:``)."""
    tree = ast.parse(path.read_text(), str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()

    def target(name: str) -> None:
        if name.split(".")[0] in PACKAGES:
            found.add(name)

    def visit(node: ast.AST) -> None:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            for child in node.orelse:
                visit(child)
            return
        if isinstance(node, ast.Import):
            for a in node.names:
                target(a.name)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            for a in node.names:
                sub = f"{base}.{a.name}"
                target(sub if sub in MODULES else base)
        for child in ast.iter_child_nodes(node):
            visit(child)

    visit(tree)
    found.discard(module)
    return {m for m in found if m in MODULES}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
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

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph)))
    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_cycle_finder_finds_a_cycle_through_function_level_imports(tmp_path):
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    f = tmp_path / "m.py"
    f.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                 "    from baselines import policies\n"
                 "def g():\n    from baselines.evaluate import SUITES\n")
    assert _imports("baselines.m", f) == {"baselines.evaluate"}


def test_no_import_cycle_in_the_project():
    graph = {m: _imports(m, p) for m, p in MODULES.items()}
    assert not _cycles(graph), f"import cycles: {_cycles(graph)}"
