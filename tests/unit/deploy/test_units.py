"""deploy/units.py: the systemd units' ExecStart= as systemd would run it."""

from __future__ import annotations

from pathlib import Path

import pytest

from deploy.units import UnitError, exec_start

VENV, ETC, VAR = Path("/v"), Path("/site/etc"), Path("/site/var")
SITE = {"CAMPUS": "/site/etc/campus.toml", "MODE": "meter-campus"}


def test_the_agent_unit_with_its_specifiers_and_site_settings() -> None:
    argv = exec_start("edge-agent@.service", instance="B3", environment=SITE, venv=VENV,
                      etc_dir=ETC, state_root=VAR)
    assert argv == ["/v/bin/edge-agent", "--campus", "/site/etc/campus.toml", "--building",
                    "B3", "--mode", "meter-campus", "--config", "/site/etc/tls/B3.json5",
                    "--plant-state", "/site/var/campus-dr/B3.plant.json"]


def test_a_lone_variable_is_split_into_words_or_dropped_when_unset() -> None:
    with_metrics = exec_start("campus-dr-meter.service", environment={
        **SITE, "METRICS_FLAGS": "--metrics 127.0.0.1:9100"}, venv=VENV, etc_dir=ETC,
        state_root=VAR)
    assert with_metrics[-3:] == ["--history", "--metrics", "127.0.0.1:9100"]
    without = exec_start("campus-dr-meter.service", environment=SITE, venv=VENV, etc_dir=ETC,
                         state_root=VAR)
    assert without[-1] == "--history"
    assert not any("$" in word for word in without)


def test_a_missing_site_setting_is_named() -> None:
    with pytest.raises(UnitError, match=r"edge-agent@.service: ExecStart= needs \$\{MODE\}"):
        exec_start("edge-agent@.service", instance="B1", environment={"CAMPUS": "c.toml"},
                   venv=VENV, etc_dir=ETC, state_root=VAR)
