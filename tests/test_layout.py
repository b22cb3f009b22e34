"""The code's layout (issue #25 §3): no two modules import each other, no module reaches into another's
private names, and each subcommand is a thin stage module that `gazemimic.cli` imports only by name."""

from __future__ import annotations

import ast
from pathlib import Path

from gazemimic.cli import COMMANDS
from gazemimic.imports import SRC, imported_modules, module_file

PACKAGE_DIR = SRC / "gazemimic"


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE_DIR.rglob("*.py"):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    return {m: {i for i in imported_modules(p, m) if i in mods and i != m} for m, p in mods.items()}


def test_no_import_circles():
    graph = _graph()
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    circles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            part = []
            while True:
                w = stack.pop()
                part.append(w)
                if w == v:
                    break
            if len(part) > 1:
                circles.append(sorted(part))

    for v in graph:
        if v not in index:
            visit(v)
    assert not circles, f"modules that import each other (one concept in two places): {circles}"


def test_no_module_imports_another_modules_private_names():
    found = []
    for module, path in _modules().items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("gazemimic"):
                private = [a.name for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
                if private:
                    found.append(f"{module}: from {node.module} import {', '.join(private)}")
    assert not found, "\n".join(found)


def test_the_dispatcher_imports_no_stage_and_each_stage_module_is_thin():
    cli = imported_modules(PACKAGE_DIR / "cli.py", "gazemimic.cli")
    # stage modules by name only (COMMANDS); tracking (standard library only) words a store's error
    assert cli <= {"gazemimic", "gazemimic.errors", "gazemimic.tracking"}, cli
    for command, name in COMMANDS.items():
        path = module_file(f"gazemimic.stages.{name}")
        assert path is not None, command
        tree = ast.parse(path.read_text(encoding="utf-8"))
        top = {
            n.module for n in tree.body if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("gazemimic")
        }
        # at module level only what argparse needs: the library is imported inside run()
        assert top <= {"gazemimic.stages.options", "gazemimic.errors"}, (command, top)
        names = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
        assert {"add_arguments", "run"} <= names, command
