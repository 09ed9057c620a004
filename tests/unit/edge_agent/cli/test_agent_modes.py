"""The modes an edge agent takes (``edge-agent --mode``)."""

from __future__ import annotations

import pytest

from edge_agent.cli.agent import build_parser


def test_an_agent_refuses_a_baseline_mode(capsys: pytest.CaptureFixture[str]) -> None:
    """Only the leader hears the commitment: a baseline's followers would do nothing."""
    for mode in ("fixed-offset", "open-loop"):
        with pytest.raises(SystemExit) as exit_:
            build_parser().parse_args(["--building", "B1", "--mode", mode])
        assert exit_.value.code == 2
        assert f"invalid choice: '{mode}'" in capsys.readouterr().err
    assert build_parser().parse_args(["--building", "B1", "--mode", "paper"]).mode == "paper"
