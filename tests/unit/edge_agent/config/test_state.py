"""The state directory and the atomic JSON write (edge_agent/config/state.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from edge_agent.config.state import STATE_ENV, state_dir, state_file, write_json_atomic


def test_atomic_write_replaces_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "state.json"
    write_json_atomic(path, {"a": 1})
    write_json_atomic(path, {"a": 2.5})
    assert json.loads(path.read_text()) == {"a": 2.5}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["state.json"]


def test_the_state_directory_is_the_environment_s_else_xdg_state_home(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(STATE_ENV, str(tmp_path))
    assert state_file("ucr", "meter.sqlite") == tmp_path / "ucr-meter.sqlite"
    monkeypatch.delenv(STATE_ENV)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert state_dir() == tmp_path / "home" / ".local" / "state" / "campus-dr"
