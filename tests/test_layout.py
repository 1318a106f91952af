"""The layout's rules, checked on the source (every import statement, also those inside
functions), so that a lazy import cannot hide a dependency that a run-time check would miss."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOP = ("inference", "data", "training", "export", "benchmarks", "cli", "rosio")
#: What the robot's runtime may import besides the standard library (the base install).
RUNTIME_THIRD_PARTY = {"numpy", "cv2", "onnxruntime", "yaml", "tqdm"}


def _modules() -> dict[str, Path]:
    """Every module of the package, by dotted name (``stairloc.inference.pipeline``)."""
    out = {}
    for top in TOP:
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(("stairloc", *parts))] = path
    return out


def _imports(path: Path, module_level_only: bool = False) -> set[str]:
    """The absolute module names ``path`` imports (``from x import y`` gives ``x``)."""
    tree = ast.parse(path.read_text(), str(path))
    nodes = tree.body if module_level_only else ast.walk(tree)
    names: set[str] = set()
    for node in nodes:
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}: relative import (the project uses absolute ones)"
            names.add(node.module)
    return names


def _package_of(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if parts[0] == "stairloc" and len(parts) > 1 and parts[1] in TOP else None


MODULES = _modules()


def test_the_source_tree_was_found():
    assert len(MODULES) > 60 and "stairloc.inference.pipeline" in MODULES


@pytest.mark.parametrize("name", sorted(n for n in MODULES if n.startswith("stairloc.inference")))
def test_inference_imports_only_itself_and_the_runtime_dependencies(name):
    stdlib = sys.stdlib_module_names
    for imported in _imports(MODULES[name]):
        root = imported.split(".")[0]
        if root == "stairloc":
            assert imported == "stairloc" or imported.startswith("stairloc.inference"), (
                f"{name} imports {imported}: inference/ imports nothing else of the project")
        else:
            assert root in stdlib or root in RUNTIME_THIRD_PARTY, (
                f"{name} imports {imported}: not in the base install")


@pytest.mark.parametrize("name", sorted(n for n in MODULES
                                        if n.startswith("stairloc.inference.common")))
def test_the_common_helpers_import_nothing_else_of_the_project(name):
    outside = [i for i in _imports(MODULES[name])
               if i.split(".")[0] == "stairloc" and not i.startswith("stairloc.inference.common")]
    assert not outside, f"{name} imports {outside}"


def test_no_import_cycle_between_the_top_level_packages():
    graph: dict[str, set[str]] = {t: set() for t in TOP}
    for name, path in MODULES.items():
        src = _package_of(name)
        for imported in _imports(path):
            dst = _package_of(imported)
            if dst and dst != src:
                graph[src].add(dst)
    # Depth-first search; a grey node met again closes a cycle.
    state: dict[str, int] = {}

    def visit(node: str, trail: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                cycle = trail[trail.index(nxt):] + [node, nxt] if nxt in trail else [node, nxt]
                pytest.fail(f"import cycle: {' -> '.join(cycle)}")
            if nxt not in state:
                visit(nxt, [*trail, node])
        state[node] = 2

    for top in TOP:
        if top not in state:
            visit(top, [])
    # The layering the docs describe (docs/architecture.md).
    assert graph["inference"] == set()
    assert graph["data"] <= {"inference"}
    assert graph["training"] <= {"inference", "data"}
    assert graph["export"] <= {"inference", "data", "training"}
    assert graph["rosio"] <= {"inference"}          # robot I/O: frames in, nothing above
    assert "cli" not in set().union(*(graph[t] for t in TOP if t != "cli"))


def test_command_modules_load_without_the_heavy_dependencies():
    """``stairloc --help`` and a user's mistake stay fast: a command module imports the
    standard library, the CLI's own helpers and the common module when loaded; numpy,
    onnxruntime and torch only when its command runs."""
    allowed = ("stairloc.cli", "stairloc.inference.common")
    light = ("stairloc", "__future__")
    for name, path in MODULES.items():
        if not name.startswith("stairloc.cli") or name.endswith(("demo_scenes", "detect_images")):
            continue
        for imported in _imports(path, module_level_only=True):
            root = imported.split(".")[0]
            assert (root in sys.stdlib_module_names or imported in light
                    or imported.startswith(allowed) or root == "yaml"), (
                f"{name} imports {imported} when loaded")


def test_every_source_folder_is_a_package_listed_in_pyproject():
    tomllib = pytest.importorskip("tomllib", reason="tomllib is in the standard library from 3.11")
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
                 ["packages"])
    folders = {p.parent for p in MODULES.values()}
    for folder in folders:
        assert (folder / "__init__.py").is_file(), f"{folder}: no __init__.py"
        dotted = ".".join(("stairloc", *folder.relative_to(ROOT).parts))
        assert dotted in listed, f"{dotted} is not in pyproject's packages (not installed)"
