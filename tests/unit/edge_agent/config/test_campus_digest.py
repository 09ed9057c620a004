"""The campus digest: equal for equal values, different when one value differs."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

import pytest

from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus
from edge_agent.config.digest import campus_digest
from edge_agent.net.wire import Decoder, PowerReading


def test_digest_ignores_comments_and_units_spelling(tmp_path: Path) -> None:
    text = DEFAULT_CAMPUS.read_text()
    same = tmp_path / "same.toml"
    # a comment more, and the same capacitance written in kJ/degC instead of kWh/degC
    same.write_text("# a copy\n" + text.replace('thermal_capacitance = "7.5 kWh/degC"',
                                                'thermal_capacitance = "27000 kJ/degC"'))
    assert 'thermal_capacitance = "27000 kJ/degC"' in same.read_text()
    reference = campus_digest(load_campus(DEFAULT_CAMPUS))
    assert len(reference) == 16 and int(reference, 16) >= 0
    assert campus_digest(load_campus(same)) == reference


def test_one_value_changes_the_digest(tmp_path: Path) -> None:
    text = DEFAULT_CAMPUS.read_text()
    changed = tmp_path / "changed.toml"
    changed.write_text(text.replace('thermal_resistance = "1.00 degC/kW"',
                                    'thermal_resistance = "1.05 degC/kW"', 1))
    assert changed.read_text() != text
    assert campus_digest(load_campus(changed)) != campus_digest(load_campus(DEFAULT_CAMPUS))


def test_decoder_rejects_another_campus_logged_once_per_sender(
        caplog: pytest.LogCaptureFixture) -> None:
    ours, theirs = "0123456789abcdef", "fedcba9876543210"
    decoder = Decoder(logging.getLogger("test"), campus_digest=ours)
    key = "dr/ucr-campus/building/B3/power"

    def reading(seq: int, digest: str | None) -> bytes:
        return PowerReading(sender="B3", seq=seq, tick=seq, campus_time_s=60.0 + seq,
                            wall_time_s=time.time(), power_kw=50.0,
                            campus_digest=digest).encode()

    assert decoder.decode(reading(0, ours), PowerReading, key, "B3") is not None
    assert decoder.decode(reading(1, None), PowerReading, key, "B3") is not None  # a tool
    for seq in range(2, 6):
        assert decoder.decode(reading(seq, theirs), PowerReading, key, "B3") is None
    assert decoder.counts()["campus"] == 4
    assert decoder.campus.mismatched == {"B3": theirs}
    assert caplog.text.count("runs another campus file") == 1
    # the sender's clock, from the accepted messages' wall times
    offset = decoder.clock.offset("B3")
    assert offset is not None and -1.0 < offset <= 0.0


def test_a_malformed_digest_is_a_schema_error() -> None:
    decoder = Decoder(campus_digest="0123456789abcdef")
    bad = PowerReading(sender="B3", seq=0, tick=0, campus_time_s=60.0, wall_time_s=1.0,
                       power_kw=1.0).model_dump() | {"campus_digest": "not hex"}
    assert decoder.decode(json.dumps(bad).encode(), PowerReading, "k", "B3") is None
    assert decoder.counts()["schema"] == 1


def test_a_field_added_since_keeps_the_digest_at_its_as_before_value(tmp_path: Path) -> None:
    """A campus upgraded one host at a time: a file that leaves ``setpoint_reach`` at 1 (or
    out) keeps the digest version 0.2 gave it (0b749ac3758d76e1 for the embedded campus, as
    v0.2 printed it), so old and new agents still hear each other; a reach of 0.9 is a value."""
    reference = campus_digest(load_campus(DEFAULT_CAMPUS))
    assert reference == "0b749ac3758d76e1"
    text = DEFAULT_CAMPUS.read_text()
    explicit, narrowed = tmp_path / "explicit.toml", tmp_path / "narrowed.toml"
    explicit.write_text(text.replace('id = "B2"\n', 'id = "B2"\nsetpoint_reach = 1.0\n'))
    narrowed.write_text(text.replace('id = "B2"\n', 'id = "B2"\nsetpoint_reach = 0.9\n'))
    assert load_campus(explicit).building("B2").setpoint_reach == 1.0
    assert campus_digest(load_campus(explicit)) == reference
    assert campus_digest(load_campus(narrowed)) != reference
