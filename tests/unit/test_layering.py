"""The package layering and size limits of issue 10, checked from the AST of every module.

``edge_agent`` ← ``leader_console`` ← ``deploy``: ``edge_agent`` imports neither of the others,
``leader_console`` does not import ``deploy``.  No function longer than 80 lines and no class
longer than 250 (docstrings included).
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("edge_agent", "leader_console", "deploy")
FORBIDDEN = {"edge_agent": ("leader_console", "deploy"), "leader_console": ("deploy",),
             "deploy": ()}
MAX_FUNCTION_LINES, MAX_CLASS_LINES = 80, 250


@cache
def modules() -> list[tuple[str, Path, ast.Module]]:
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            found.append((package, path, ast.parse(path.read_text(), str(path))))
    return found


def imported(tree: ast.Module) -> list[str]:
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.append(node.module)
    return names


def lengths(tree: ast.Module) -> list[tuple[str, str, int]]:
    """(kind, name, lines) of every function and class, nested ones included."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            assert node.end_lineno is not None
            kind = "class" if isinstance(node, ast.ClassDef) else "function"
            out.append((kind, node.name, node.end_lineno - node.lineno + 1))
    return out


def test_the_packages_are_found() -> None:
    found = {package for package, _, _ in modules()}
    assert found == set(PACKAGES)
    assert len(modules()) > 40


def test_dependencies_run_one_way() -> None:
    wrong = [f"{path.relative_to(ROOT)} imports {name}"
             for package, path, tree in modules() for name in imported(tree)
             if name.split(".")[0] in FORBIDDEN[package]]
    assert wrong == []


def test_no_function_over_80_lines_and_no_class_over_250() -> None:
    too_long = [f"{path.relative_to(ROOT)}: {kind} {name} has {lines} lines"
                for _, path, tree in modules() for kind, name, lines in lengths(tree)
                if lines > (MAX_CLASS_LINES if kind == "class" else MAX_FUNCTION_LINES)]
    assert too_long == []


def test_the_check_itself_sees_a_long_function_and_a_wrong_import() -> None:
    body = "\n".join(f"    x{i} = {i}" for i in range(85))
    tree = ast.parse(f"from leader_console.simulation.kpi import event_kpis\ndef f():\n{body}\n")
    assert ("function", "f", 86) in lengths(tree)
    assert imported(tree) == ["leader_console.simulation.kpi"]
