"""The unattended policy: strict TOML, and its answers against the ceiling."""

from __future__ import annotations

from pathlib import Path

import pytest

from leader_console.openadr.policy import PolicyError, PolicyRules, answer, load_policy


def test_policy_file_is_read_strictly(tmp_path: Path) -> None:
    path = tmp_path / "policy.toml"
    path.write_text('[policy]\nanswer = "on-arrival"\nmargin_kw = 25.0\n'
                    '[signals]\nsimple_levels_kw = [0.0, 10.0, 20.0, 30.0]\n')
    policy = load_policy(path)
    assert policy.policy is not None and policy.policy.answer == "on-arrival"
    assert policy.signals.simple_levels_kw == (0.0, 10.0, 20.0, 30.0)
    path.write_text('[policy]\nmargin_kw = "25"\n')
    with pytest.raises(PolicyError, match=r"policy\.margin_kw"):
        load_policy(path)
    path.write_text('[policy]\nmargn_kw = 25.0\n')
    with pytest.raises(PolicyError, match=r"policy\.margn_kw"):
        load_policy(path)
    path.write_text('[policy\n')
    with pytest.raises(PolicyError, match=r"policy\.toml"):
        load_policy(path)


def test_opt_in_up_to_the_ceiling_less_the_margin() -> None:
    rules = PolicyRules(margin_kw=50.0)
    assert answer(rules, 500.0, 550.0, at_deadline=True).opt_in
    said = answer(rules, 501.0, 550.0, at_deadline=True)
    assert not said.opt_in and "above 500.0 kW" in said.reason


def test_commit_the_ceiling_less_margin_when_asked_more() -> None:
    rules = PolicyRules(margin_kw=50.0, above_ceiling="commit-ceiling", max_commit_kw=450.0)
    said = answer(rules, 700.0, 550.0, at_deadline=False)
    assert said.opt_in and said.commit_kw == 450.0


def test_without_a_policy_or_when_told_the_deadline_opts_out() -> None:
    assert not answer(None, 100.0, 550.0, at_deadline=True).opt_in
    assert not answer(PolicyRules(at_deadline="opt-out"), 100.0, 550.0, at_deadline=True).opt_in
    assert answer(PolicyRules(at_deadline="opt-out"), 100.0, 550.0, at_deadline=False).opt_in


def test_load_control_level_offsets_are_read_from_the_policy(tmp_path: Path) -> None:
    path = tmp_path / "policy.toml"
    path.write_text('[signals.load_control_level_offsets_kw]\n"0" = 0\n"-1" = 120\n'
                    '"-2" = 250.5\n')
    table = load_policy(path).signals.load_control_level_offsets_kw
    assert table == {"0": 0.0, "-1": 120.0, "-2": 250.5}
    path.write_text('[signals.load_control_level_offsets_kw]\n"x" = 1\n')
    with pytest.raises(PolicyError, match="load_control_level_offsets_kw"):
        load_policy(path)
