"""Benchmark processes run as installed: from compiled bytecode.

``pip install`` compiles a wheel's modules, and a host's systemd units do not set
``PYTHONDONTWRITEBYTECODE``.  A shell that sets it (this sandbox does) would have every process
compile the project's modules from source at each start: an agent's import took 0.33 s so
against 0.26 s from bytecode, and 0.6 MB more; a ``simulate`` process about 0.4 s more.  So a
benchmark compiles the code it runs first, and its children run without that variable.
"""

from __future__ import annotations

import compileall
import os
from pathlib import Path

PACKAGES = ("edge_agent", "leader_console", "deploy")


def as_installed(*trees: Path) -> None:
    """Compile the packages of each source tree; let this process's children use the bytecode."""
    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    for tree in trees:
        for package in PACKAGES:
            if (tree / package).is_dir():
                compileall.compile_dir(tree / package, quiet=1)
