"""The static import closure of `gazemimic` modules: which source files a command runs.

`dvc.yaml` lists a stage's code as the closure of its `gazemimic.stages` module (held to it by
tests/test_dvc_deps.py), and the runtime image ships the closure of what it runs (`IMAGE_MODULES`:
`gazemimic package` copies `image_sources` into its build context). Every `import` counts, at module
level or inside a function (a lazy import runs when its function does), except those under
`if TYPE_CHECKING:`, which never run. Only the standard library here: the package stage and the tests
call it.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

PACKAGE = "gazemimic"
SRC = Path(__file__).resolve().parents[1]  # the folder that holds gazemimic/
# what the runtime image runs: `gazemimic robot` (its ENTRYPOINT), the HEALTHCHECK and the Dockerfile's
# model check
IMAGE_MODULES = (
    "gazemimic.cli",
    "gazemimic.stages.robot",
    "gazemimic.runtime.health",
    "gazemimic.runtime.app",
    "gazemimic.runtime.card",
)
IMAGE_DATA = ("gazemimic/py.typed",)
# the dvc.yaml stages that build the runtime image: their code deps are also what the image ships
IMAGE_STAGES = ("package", "package-variant")


def builds_image(stage: str) -> bool:
    """Whether dvc.yaml's stage `stage` (or a foreach instance of it, `package-variant@ros2`) builds the image."""
    return stage.split("@", 1)[0] in IMAGE_STAGES


def module_file(module: str, src: Path = SRC) -> Path | None:
    """The source file of `module` under `src`, or None when it is not a module of ours."""
    base = src.joinpath(*module.split("."))
    for candidate in (base / "__init__.py", base.with_suffix(".py")):
        if candidate.is_file():
            return candidate
    return None


def _type_checking_only(node: ast.AST) -> bool:
    if not isinstance(node, ast.If):
        return False
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _import_nodes(tree: ast.AST) -> Iterable[ast.Import | ast.ImportFrom]:
    todo = [tree]
    while todo:
        node = todo.pop()
        for child in ast.iter_child_nodes(node):
            if _type_checking_only(child):
                todo.extend(child.orelse)  # type: ignore[attr-defined]
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child
            todo.append(child)


def imported_modules(path: Path, module: str, src: Path = SRC) -> set[str]:
    """The `gazemimic` modules that the file of `module` imports (a `from pkg import name` counts `pkg.name`
    when that is a module)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: set[str] = set()
    for node in _import_nodes(tree):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == PACKAGE)
            continue
        if node.level:
            parts = package.split(".")
            parts = parts[: len(parts) - (node.level - 1)]
            target = ".".join(parts + ([node.module] if node.module else []))
        else:
            target = node.module or ""
        if target.split(".")[0] != PACKAGE:
            continue
        found.add(target)
        found.update(f"{target}.{a.name}" for a in node.names if module_file(f"{target}.{a.name}", src))
    return found


def closure(roots: Iterable[str], src: Path = SRC) -> dict[str, Path]:
    """module -> file for every `gazemimic` module that importing `roots` can run, their packages'
    `__init__.py` included."""
    seen: dict[str, Path] = {}
    todo = list(roots)
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        path = module_file(module, src)
        if path is None:
            raise ValueError(f"{module}: no such module under {src}")
        seen[module] = path
        parts = module.split(".")
        todo.extend(".".join(parts[:i]) for i in range(1, len(parts)))
        todo.extend(m for m in imported_modules(path, module, src) if module_file(m, src))
    return seen


def command_modules(command: str) -> tuple[str, ...]:
    """The modules `gazemimic COMMAND` imports first: the dispatcher and the command's stage module."""
    from gazemimic.cli import COMMANDS

    return (f"{PACKAGE}.cli", f"{PACKAGE}.stages.{COMMANDS[command]}")


def command_files(command: str, src: Path = SRC) -> set[Path]:
    return set(closure(command_modules(command), src).values())


def files_under(root: Path, dep: str) -> set[str]:
    """The files a path dep of dvc.yaml covers (relative to `root`): itself, or every file under a folder
    but bytecode caches (DVC's .dvcignore leaves those out too)."""
    path = root / dep
    if path.is_dir():
        return {p.relative_to(root).as_posix() for p in path.rglob("*") if p.is_file() and "__pycache__" not in p.parts}
    return {dep}


def shortest_listing(files: set[str], root: Path) -> list[str]:
    """The shortest list of dvc.yaml deps that covers exactly `files` (paths relative to `root`): a folder
    below src/gazemimic/ where every file under it is in `files`, else the file itself."""
    out: set[str] = set()
    for f in files:
        chosen = f
        for parent in reversed(Path(f).parents[:-3]):  # never ., src/ or src/gazemimic/ itself
            if files_under(root, parent.as_posix()) <= files:
                chosen = parent.as_posix()
                break
        out.add(chosen)
    return sorted(out)


def image_sources(src: Path = SRC) -> list[Path]:
    """The files under `src` (the folder holding gazemimic/) that the runtime image ships: the import
    closure of `IMAGE_MODULES`, and the package data."""
    files = set(closure(IMAGE_MODULES, src).values()) | {src / rel for rel in IMAGE_DATA}
    return sorted(files)


def stage_code(command: str, image: bool = False, src: Path = SRC) -> set[Path]:
    """The code a dvc stage running `gazemimic COMMAND` depends on; with `image`, also what the runtime
    image it builds ships (the `package` stage)."""
    files = command_files(command, src)
    if image:
        files |= set(image_sources(src))
    return files
