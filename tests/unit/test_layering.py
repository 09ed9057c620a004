"""The architecture as a table, checked from the AST of every module (docs/architecture.md).

A *unit* is a sub-package (``edge_agent.core``), or the modules at the top of a package
(``edge_agent.<top>``: the agent itself).  Each unit may import only the units of its row of
``ALLOWED`` (and itself), so dependencies run one way: ``edge_agent`` ← ``leader_console`` ←
``deploy``, and inside each, lowest first.  The costly or I/O libraries are imported only by
the units of ``LIBRARIES``; ``edge_agent.clock``, ``edge_agent.config`` and ``edge_agent.core``
import nothing but the standard library, numpy and pydantic.  A function-level import says why
(``measured lazy import``).  No function is longer than 80 lines and no class longer than 250.
"""

from __future__ import annotations

import ast
import sys
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("edge_agent", "leader_console", "deploy")
E, L = "edge_agent", "leader_console"

EDGE_AGENT = {  # lowest first
    "clock": (),
    "config": ("clock",),
    "core": ("clock", "config"),
    "net": ("config", "core", "clock"),
    "plant": ("clock", "config", "core"),
    "dashboard": ("clock", "config", "net"),
    "bms": ("clock", "config", "core", "plant"),
    "meter": ("config", "core", "clock", "net"),
    "<top>": ("config", "core", "clock", "net", "plant", "dashboard"),
}
EVERY_EDGE_AGENT_UNIT = (*EDGE_AGENT, "cli")
LEADER_CONSOLE = {  # lowest first; every row may also import everything of edge_agent
    "simulation": (),
    "commission": (),
    "settlement": ("simulation",),
    "planning": ("simulation", "settlement"),
    "campus": ("planning",),
    "decisions": ("campus", "planning", "settlement", "simulation"),
    "openadr": ("decisions", "campus", "planning", "settlement", "simulation"),
    "<top>": (),
}
ALLOWED: dict[str, set[str]] = {
    **{f"{E}.{u}": {f"{E}.{d}" for d in deps} for u, deps in EDGE_AGENT.items()},
    f"{E}.cli": {f"{E}.{u}" for u in EDGE_AGENT},
    **{f"{L}.{u}": {f"{L}.{d}" for d in deps} | {f"{E}.{e}" for e in EVERY_EDGE_AGENT_UNIT}
       for u, deps in LEADER_CONSOLE.items()},
    f"{L}.cli": {f"{L}.{u}" for u in LEADER_CONSOLE} | {f"{E}.{e}" for e in
                                                        EVERY_EDGE_AGENT_UNIT},
    "deploy": {f"{E}.{e}" for e in EVERY_EDGE_AGENT_UNIT}
    | {f"{L}.{u}" for u in (*LEADER_CONSOLE, "cli")},
}
# the libraries that cost memory and start-up time, or talk to the outside, and who may use them
LIBRARIES = {
    "zenoh": {f"{E}.net", f"{E}.meter", f"{E}.<top>", f"{E}.cli", f"{L}.campus",
              f"{L}.decisions", f"{L}.openadr", "deploy"},
    "rerun": {f"{E}.dashboard", f"{L}.simulation", "deploy"},
    "bacpypes3": {f"{E}.bms", "deploy"},
    "pymodbus": {f"{E}.bms", "deploy"},
    "openleadr": {f"{L}.openadr"},
    "aiohttp": {f"{L}.openadr"},  # the OpenADR 3 VEN's HTTP client and webhook (openadr/v3)
    "matplotlib": {f"{L}.simulation"},
    "prometheus_client": {f"{E}.net"},
    "holidays": {f"{L}.settlement"},
    "scipy": {f"{L}.commission"},  # the commissioning fit (least_squares)
}
PURE = {f"{E}.clock": {"numpy"}, f"{E}.config": {"pydantic"},
        f"{E}.core": {"numpy", "pydantic"}}
MAX_FUNCTION_LINES, MAX_CLASS_LINES = 80, 250


@cache
def modules() -> list[tuple[str, Path, ast.Module]]:
    """(unit, path, tree) of every module of the three packages."""
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            found.append((unit_of_path(path.relative_to(ROOT)), path,
                          ast.parse(path.read_text(), str(path))))
    return found


def unit_of_path(path: Path) -> str:
    parts = path.with_suffix("").parts
    if parts[0] == "deploy":
        return "deploy"
    return f"{parts[0]}.{parts[1]}" if len(parts) > 2 else f"{parts[0]}.<top>"


def unit_of_module(name: str) -> str:
    parts = name.split(".")
    if parts[0] == "deploy":
        return "deploy"
    if len(parts) > 1 and (ROOT / parts[0] / parts[1]).is_dir():
        return f"{parts[0]}.{parts[1]}"
    return f"{parts[0]}.<top>"


def imports(tree: ast.Module) -> list[ast.Import | ast.ImportFrom]:
    return [node for node in ast.walk(tree) if isinstance(node, ast.Import | ast.ImportFrom)
            and not (isinstance(node, ast.ImportFrom) and node.level)]


def imported(node: ast.Import | ast.ImportFrom) -> list[str]:
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    return [node.module] if node.module else []


def wrong_imports(unit: str, tree: ast.Module) -> list[str]:
    """Every import of ``tree`` (a module of ``unit``) that the tables do not allow."""
    wrong = []
    for node in imports(tree):
        for name in imported(node):
            top = name.split(".")[0]
            if top in PACKAGES:
                other = unit_of_module(name)
                if other != unit and other not in ALLOWED[unit]:
                    wrong.append(f"{name} (unit {other})")
            elif top in LIBRARIES and unit not in LIBRARIES[top]:
                wrong.append(f"{name} (library)")
            elif unit in PURE and top not in sys.stdlib_module_names and top != "__future__" \
                    and top not in PURE[unit]:
                wrong.append(f"{name} (not standard library, numpy or pydantic)")
    return wrong


def unexplained_lazy_imports(tree: ast.Module, source: str) -> list[int]:
    """Lines of imports inside functions without a "lazy import" comment just above."""
    lines = source.splitlines()
    at_top: set[int] = set()
    for node in tree.body:  # module level, including `if TYPE_CHECKING:` and try blocks
        at_top.update(id(n) for n in ast.walk(node) if not isinstance(
            node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef))
    found = []
    for node in imports(tree):
        if id(node) in at_top:
            continue
        above = lines[max(node.lineno - 3, 0):node.lineno - 1]
        if not any("lazy import" in line for line in above):
            found.append(node.lineno)
    return found


def lengths(tree: ast.Module) -> list[tuple[str, str, int]]:
    """(kind, name, lines) of every function and class, nested ones included."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            assert node.end_lineno is not None
            kind = "class" if isinstance(node, ast.ClassDef) else "function"
            out.append((kind, node.name, node.end_lineno - node.lineno + 1))
    return out


def test_every_unit_is_in_the_table() -> None:
    units = {unit for unit, _, _ in modules()}
    assert units == set(ALLOWED), units ^ set(ALLOWED)
    assert len(modules()) > 100


def test_dependencies_run_one_way() -> None:
    wrong = [f"{path.relative_to(ROOT)} imports {name}"
             for unit, path, tree in modules() for name in wrong_imports(unit, tree)]
    assert wrong == []


def test_function_level_imports_say_why() -> None:
    unexplained = [f"{path.relative_to(ROOT)}:{line}" for _, path, tree in modules()
                   for line in unexplained_lazy_imports(tree, path.read_text())]
    assert unexplained == []


def test_no_function_over_80_lines_and_no_class_over_250() -> None:
    too_long = [f"{path.relative_to(ROOT)}: {kind} {name} has {lines} lines"
                for _, path, tree in modules() for kind, name, lines in lengths(tree)
                if lines > (MAX_CLASS_LINES if kind == "class" else MAX_FUNCTION_LINES)]
    assert too_long == []


def test_the_check_sees_a_planted_zenoh_import_into_the_core() -> None:
    tree = ast.parse("import numpy as np\nimport zenoh\nfrom edge_agent.config.units import x\n")
    assert wrong_imports(f"{E}.core", tree) == ["zenoh (library)"]
    tree = ast.parse("import sklearn.linear_model\n")
    assert wrong_imports(f"{E}.core", tree) == [
        "sklearn.linear_model (not standard library, numpy or pydantic)"]


def test_the_check_sees_a_planted_upward_import() -> None:
    assert wrong_imports(f"{E}.core", ast.parse("from edge_agent.net.wire import Decoder\n")) \
        == ["edge_agent.net.wire (unit edge_agent.net)"]
    assert wrong_imports(f"{E}.bms", ast.parse("from edge_agent.tick import ControlTick\n")) \
        == ["edge_agent.tick (unit edge_agent.<top>)"]
    assert wrong_imports(f"{E}.<top>", ast.parse("import leader_console.simulation.kpi\n")) \
        == ["leader_console.simulation.kpi (unit leader_console.simulation)"]
    assert wrong_imports(f"{L}.simulation", ast.parse(
        "from leader_console.decisions.log import Decision\n")) == [
        "leader_console.decisions.log (unit leader_console.decisions)"]
    assert wrong_imports(f"{L}.openadr", ast.parse("from deploy.launch import main\n")) == [
        "deploy.launch (unit deploy)"]


def test_the_check_sees_an_unexplained_lazy_import_and_a_long_function() -> None:
    source = ("def f():\n    import json\n    return json\n\n"
              "def g():\n    # measured lazy import: costs 1 s\n    import json\n    return json\n")
    assert unexplained_lazy_imports(ast.parse(source), source) == [2]
    body = "\n".join(f"    x{i} = {i}" for i in range(85))
    assert ("function", "f", 86) in lengths(ast.parse(f"def f():\n{body}\n"))
