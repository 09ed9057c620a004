"""pyproject.toml and the committed lock (requirements/lock.txt) agree.

The README's commands and CI install with ``-c requirements/lock.txt``: a range in pyproject that
the lock's pin does not satisfy, a dependency missing from the lock, or a pin that nothing needs
any more would make next month's machine install something other than what was tested.
Refresh the lock with the command in the README ("Dependencies").
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[2]
PROJECT = "campus-dr"


def pyproject_requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    lines = [*project["dependencies"],
             *(r for extra in project["optional-dependencies"].values() for r in extra)]
    return [Requirement(line) for line in lines]


def read_lock() -> tuple[dict[str, Version], dict[str, set[str]]]:
    """Pins and, per pin, what pip-compile says needs it (its ``# via`` lines)."""
    pins: dict[str, Version] = {}
    needed_by: dict[str, set[str]] = {}
    current: str | None = None
    for line in (ROOT / "requirements" / "lock.txt").read_text().splitlines():
        pin = re.match(r"^([A-Za-z0-9_.-]+)==([^\s;]+)", line)
        if pin:
            current = canonicalize_name(pin.group(1))
            pins[current] = Version(pin.group(2))
            needed_by[current] = set()
            continue
        via = re.match(r"^\s+#\s+(?:via\s+)?([A-Za-z0-9_.-]+)(?:\s|$)", line)
        if current is not None and via and via.group(1) != "via":
            needed_by[current].add(canonicalize_name(via.group(1)))
    return pins, needed_by


def test_every_dependency_is_pinned_within_its_range() -> None:
    pins, _ = read_lock()
    problems = []
    for requirement in pyproject_requirements():
        name = canonicalize_name(requirement.name)
        if name not in pins:
            problems.append(f"{requirement} is in pyproject but not in the lock")
        elif not requirement.specifier.contains(pins[name], prereleases=True):
            problems.append(f"the lock pins {name}=={pins[name]} outside {requirement}")
    assert not problems, "; ".join(problems)


def test_every_pin_is_needed_by_pyproject_or_another_pin() -> None:
    pins, needed_by = read_lock()
    direct = {canonicalize_name(r.name) for r in pyproject_requirements()}
    problems = []
    for name, sources in needed_by.items():
        if PROJECT in sources and name not in direct:
            problems.append(f"{name} is pinned for {PROJECT} but pyproject no longer asks for it")
        if not sources & ({PROJECT} | set(pins)):
            problems.append(f"nothing in the lock or pyproject needs {name}")
    assert not problems, "; ".join(problems)


def test_every_direct_dependency_has_an_upper_bound() -> None:
    unbounded = [str(r) for r in pyproject_requirements()
                 if not any(spec.operator in ("<", "<=", "==", "~=") for spec in r.specifier)]
    assert not unbounded, f"no upper bound: {unbounded}"
