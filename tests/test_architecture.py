"""The house rules of docs/ARCHITECTURE.md, checked on the source: dependencies point one way,
no import cycle, files under 500 lines and functions under 80."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("human_models", "reach_envs", "baselines", "leaderboard")  # left to right
#: leaderboard's sub-packages, left to right: a module imports only its own and those to its left
LAYERS = ("trust", "protocol", "execution", "publish", "cli")
MAX_FILE_LINES = 500
MAX_FUNCTION_LINES = 80


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


MODULES = _modules()


def _resolve(name: str) -> str | None:
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _imported(node: ast.AST, module: str, is_package: bool) -> set[str]:
    """Project modules imported by one top-level statement (not under TYPE_CHECKING)."""
    found: set[str] = set()
    for n in ast.walk(node):
        if isinstance(n, ast.Import):
            found.update(a.name for a in n.names)
        elif isinstance(n, ast.ImportFrom):
            base = module if is_package else module.rpartition(".")[0]
            for _ in range(max(n.level - 1, 0)):
                base = base.rpartition(".")[0]
            target = (f"{base}.{n.module}" if n.module else base) if n.level else n.module
            found.add(target)
            found.update(f"{target}.{a.name}" for a in n.names)
    return {m for m in map(_resolve, found) if m is not None}


def _import_graph(run_time: bool = False) -> dict[str, set[str]]:
    """Module -> the project modules it imports at import time (function bodies and
    ``if TYPE_CHECKING:`` blocks excluded), or with `run_time` also those its functions and
    methods import when they run (``TYPE_CHECKING`` blocks still excluded)."""
    graph = {}
    for module, path in MODULES.items():
        deps: set[str] = set()
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
            if not run_time and isinstance(
                node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef
            ):
                continue
            deps |= _imported(node, module, path.name == "__init__.py")
        graph[module] = deps - {module}
    return graph


def _wrong_direction(graph: dict[str, set[str]]) -> list[str]:
    rank = {pkg: i for i, pkg in enumerate(PACKAGES)}
    return [
        f"{a} imports {b}"
        for a, deps in graph.items()
        for b in deps
        if rank[b.split(".")[0]] > rank[a.split(".")[0]]
    ]


def _layer(module: str) -> str | None:
    """The leaderboard sub-package of `module` (None outside them)."""
    parts = module.split(".")
    return parts[1] if parts[0] == "leaderboard" and len(parts) > 2 else None


def _wrong_layer(graph: dict[str, set[str]]) -> list[str]:
    rank = {layer: i for i, layer in enumerate(LAYERS)}
    return [
        f"{a} imports {b}"
        for a, deps in graph.items()
        for b in deps
        if (la := _layer(a)) and (lb := _layer(b)) and rank[lb] > rank[la]
    ]


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of `graph` (as a path that returns to its start), or None."""
    done: set[str] = set()

    def visit(module: str, path: list[str]) -> list[str] | None:
        if module in path:
            return [*path[path.index(module) :], module]
        if module in done:
            return None
        for dep in sorted(graph.get(module, ())):
            found = visit(dep, [*path, module])
            if found:
                return found
        done.add(module)
        return None

    return next((c for c in (visit(m, []) for m in sorted(graph)) if c), None)


def test_dependencies_point_one_way() -> None:
    wrong = _wrong_direction(_import_graph(run_time=True))
    assert not wrong, f"a package imports one to its right (move the code left): {wrong}"


def test_the_leaderboard_sub_packages_point_one_way() -> None:
    """Every leaderboard module lives in a sub-package of `LAYERS`, and a sub-package imports
    only its own modules and those of the sub-packages to its left, at run time too."""
    loose = [m for m in MODULES if m.startswith("leaderboard.") and m.count(".") == 1]
    assert set(loose) <= {*(f"leaderboard.{layer}" for layer in LAYERS), "leaderboard.__main__"}
    wrong = _wrong_layer(_import_graph(run_time=True))
    assert not wrong, f"a sub-package imports one to its right (move the code left): {wrong}"


@pytest.mark.parametrize("run_time", [False, True], ids=["import-time", "run-time"])
def test_no_import_cycle(run_time: bool) -> None:
    """No cycle among the imports made at import time, nor among all imports including those
    inside functions (a function-level import hides a cycle from the interpreter, not from the
    design)."""
    cycle = _cycle(_import_graph(run_time))
    assert cycle is None, f"import cycle: {' -> '.join(cycle or [])}"


def test_the_checks_can_fail() -> None:
    """The graph is read from the source, and a planted cycle or wrong import is found."""
    graph = _import_graph()
    assert "human_models.data" in graph["human_models"]
    assert "baselines.base" in graph["baselines.pft"]
    planted = {**graph, "baselines.base": graph["baselines.base"] | {"baselines.pft"}}
    assert _cycle(planted) is not None
    planted = {
        **graph,
        "human_models.data": graph["human_models.data"] | {"leaderboard.protocol.store"},
    }
    assert _wrong_direction(planted) == ["human_models.data imports leaderboard.protocol.store"]
    planted = {
        **graph,
        "leaderboard.trust.seal": graph["leaderboard.trust.seal"] | {"leaderboard.protocol.data"},
    }
    assert _wrong_layer(planted) == ["leaderboard.trust.seal imports leaderboard.protocol.data"]
    # an import inside a function is seen by the run-time graph only
    assert "leaderboard.execution.runner" not in graph["leaderboard.cli.board"]
    assert "leaderboard.execution.runner" in _import_graph(run_time=True)["leaderboard.cli.board"]


def _source_files() -> list[Path]:
    return [
        *MODULES.values(),
        *sorted((ROOT / "scripts").glob("*.py")),
        *sorted((ROOT / "benchmarks").glob("*.py")),
    ]


def test_files_and_functions_stay_small() -> None:
    long_files, long_functions = [], []
    for path in _source_files():
        text = path.read_text(encoding="utf-8")
        rel = path.relative_to(ROOT)
        if len(text.splitlines()) > MAX_FILE_LINES:
            long_files.append(f"{rel} ({len(text.splitlines())} lines)")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long_functions.append(f"{rel}:{node.lineno} {node.name} ({n} lines)")
    assert not long_files, f"split these files by concern: {long_files}"
    assert not long_functions, f"split these functions into steps: {long_functions}"
