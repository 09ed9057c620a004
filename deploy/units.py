"""The command lines of the systemd units (deploy/systemd/), as systemd would run them.

``try_multihost --real-time`` starts the agents and the meter with exactly their unit's
``ExecStart=``, so that what is tried is what is deployed: no clock argument, each process
started on its own.  systemd's specifiers and environment are substituted here the way systemd
does for these units: ``%i`` (the instance), ``%S`` (the state root, /var/lib), ``${VAR}`` and
``$VAR`` (from the unit's EnvironmentFile; an unset ``$VAR`` standing alone is dropped, as
systemd drops an empty word); the install prefix /opt/campus-dr/venv and /etc/campus-dr are
moved to where this machine has them.
"""

from __future__ import annotations

import re
import shlex
from collections.abc import Mapping
from pathlib import Path

UNIT_DIR = Path(__file__).resolve().parent / "systemd"
VENV_PREFIX = "/opt/campus-dr/venv"
ETC_PREFIX = "/etc/campus-dr"
_VARIABLE = re.compile(r"\$\{(\w+)\}|\$(\w+)")


class UnitError(ValueError):
    """A unit without an ExecStart, or one naming a variable the environment lacks."""


def exec_start(unit: str, *, instance: str = "", environment: Mapping[str, str],
               venv: Path, etc_dir: Path, state_root: Path) -> list[str]:
    """The argv of ``unit``'s ExecStart= (``unit`` a file name in deploy/systemd/)."""
    text = (UNIT_DIR / unit).read_text()
    lines = [line for line in text.splitlines() if line.startswith("ExecStart=")]
    if len(lines) != 1:
        raise UnitError(f"{unit}: expected one ExecStart=, found {len(lines)}")
    line = lines[0].removeprefix("ExecStart=")
    line = line.replace(VENV_PREFIX, str(venv)).replace(ETC_PREFIX, str(etc_dir))
    line = line.replace("%i", instance).replace("%S", str(state_root))
    argv: list[str] = []
    for word in shlex.split(line):
        braced = _VARIABLE.fullmatch(word)
        if braced and braced.group(2) is not None:  # $VAR alone: unset or empty → no word
            value = environment.get(braced.group(2), "")
            argv += shlex.split(value)
            continue
        argv.append(_VARIABLE.sub(lambda m: _lookup(unit, m, environment), word))
    return argv


def _lookup(unit: str, match: re.Match[str], environment: Mapping[str, str]) -> str:
    name = match.group(1) or match.group(2)
    if name not in environment:
        raise UnitError(f"{unit}: ExecStart= needs ${{{name}}}, which the environment lacks")
    return environment[name]
