"""The console's command table: each command line loads only its command's group."""

from __future__ import annotations

import argparse
import importlib
import subprocess
import sys

import pytest

from leader_console.cli import GROUPS, build_parser, command_of


def registered(parser: argparse.ArgumentParser) -> list[str]:
    actions = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return list(actions[0].choices)


@pytest.mark.parametrize("group", list(GROUPS))
def test_each_group_registers_exactly_its_commands(group: str) -> None:
    parser = argparse.ArgumentParser()
    commands = parser.add_subparsers()
    importlib.import_module(f"leader_console.cli.{group}").register(commands)
    assert registered(parser) == list(GROUPS[group])


def test_a_command_builds_only_its_group_and_anything_else_builds_all() -> None:
    assert registered(build_parser("simulate")) == ["simulate", "certify", "merge"]
    every = [name for names in GROUPS.values() for name in names]
    assert registered(build_parser(None)) == every
    assert registered(build_parser("simulat")) == every  # argparse then names the choices


def test_the_command_word_is_the_first_word_that_is_not_an_option() -> None:
    assert command_of(["simulate", "--scenario", "C"]) == "simulate"
    assert command_of(["--version"]) is None
    assert command_of([]) is None


def test_simulate_loads_no_other_group() -> None:
    code = ("import sys; from leader_console.cli import build_parser; "
            "build_parser('simulate'); print(' '.join(sorted(sys.modules)))")
    loaded = set(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                check=True).stdout.split())
    assert "leader_console.cli.simulation" in loaded
    for other in ("openadr", "commission", "events", "status"):
        assert f"leader_console.cli.{other}" not in loaded
