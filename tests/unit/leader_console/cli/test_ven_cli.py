"""`ven` and `respond` refuse bad input with one line and exit 2, before any network."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import pytest

from leader_console.cli import main
from leader_console.openadr.signals import OadrEvent, RequestInterval
from leader_console.openadr.store import VenStore


@pytest.mark.parametrize(("url", "extra", "message"), [
    ("http://vtn.example/OpenADR2/Simple/2.0b", [], "plain http to a non-loopback VTN"),
    ("https://vtn.example/OpenADR2/Simple/2.0b", [], "requires a client certificate"),
    ("ftp://127.0.0.1/x", [], "expected http(s)"),
    ("http://127.0.0.1:8080/x", ["--cert", "ven.pem"], "--cert and --key go together"),
    ("https://vtn.example/x", ["--cert", "nope.pem", "--key", "nope.key"], "no such file"),
])
def test_ven_refuses_an_insecure_or_incomplete_transport(
        url: str, extra: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["ven", "--vtn-url", url, "--ven-name", "c", *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_ven_refuses_a_bad_policy(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    policy = tmp_path / "p.toml"
    policy.write_text("[policy]\nmargin_kw = -5.0\n")
    assert main(["ven", "--vtn-url", "http://127.0.0.1:1/x", "--ven-name", "c",
                 "--policy", str(policy)]) == 2
    assert "policy.margin_kw" in capsys.readouterr().err


def test_respond_checks_the_event_and_the_commit(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    store_path = tmp_path / "ven.sqlite"
    assert main(["respond", "E1", "--opt-in", "--store", str(store_path)]) == 2
    assert "no VEN store" in capsys.readouterr().err
    start = datetime(2099, 7, 1, 23, 0, tzinfo=UTC).timestamp()
    store = VenStore(store_path)
    store.record_event("E1", 0, request_id=None, status="pending", event=OadrEvent(
        event_id="E1", modification_number=0, status="far", signal_name="LOAD_DISPATCH",
        signal_type="delta", intervals=(RequestInterval(start_s=start, duration_s=3600.0,
                                                        payload=-300.0, reduce_kw=300.0),),
        start_s=start, duration_s=3600.0, response_required=True))
    store.record_event("M", 0, request_id=None, status="refused", event=None,
                       refused_reason="SIMPLE level must be 0, 1, 2 or 3")
    store.set_preview("E1", 0, {"pieces": [], "peak_kw": 300.0, "ceiling_kw": 500.0}, "text")
    store.close()
    assert main(["respond", "E9", "--opt-in", "--store", str(store_path)]) == 2
    assert "no event 'E9' to answer (events: E1, M)" in capsys.readouterr().err
    assert main(["respond", "M", "--opt-in", "--store", str(store_path)]) == 2
    assert "refused" in capsys.readouterr().err
    assert main(["respond", "E1", "--opt-in", "--commit", "350kW", "--store",
                 str(store_path)]) == 2
    assert "at most the request (300 kW)" in capsys.readouterr().err
    assert main(["respond", "E1", "--opt-out", "--commit", "100kW", "--store",
                 str(store_path)]) == 2
    with pytest.raises(SystemExit):  # argparse: one of --opt-in/--opt-out is required
        main(["respond", "E1", "--store", str(store_path)])


def test_respond_waits_for_the_preview_then_answers_or_says_why_not(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A new event is `previewing`: respond waits (bounded) instead of failing at once."""
    import threading

    store_path = tmp_path / "ven.sqlite"
    start = datetime(2099, 7, 1, 23, 0, tzinfo=UTC).timestamp()
    store = VenStore(store_path)
    store.record_event("E1", 0, request_id=None, status="pending", event=OadrEvent(
        event_id="E1", modification_number=0, status="far", signal_name="SIMPLE",
        signal_type="level", intervals=(RequestInterval(start_s=start, duration_s=3600.0,
                                                        payload=1.0, reduce_kw=100.0),),
        start_s=start, duration_s=3600.0, response_required=True))
    assert main(["respond", "E1", "--opt-in", "--wait-preview", "0.6s", "--store",
                 str(store_path)]) == 4  # never previewed: refused, saying why
    err = capsys.readouterr().err
    assert "being previewed" in err and "no preview yet" in err
    later = threading.Timer(0.5, lambda: store.set_preview(
        "E1", 0, {"pieces": [], "peak_kw": 100.0, "ceiling_kw": 50.0}, "text"))
    later.start()  # the VEN's preview arrives while respond waits: it goes on to check it
    assert main(["respond", "E1", "--opt-in", "--commit", "150kW", "--wait-preview", "20s",
                 "--store", str(store_path)]) == 2
    later.join()
    assert "at most the request (100 kW)" in capsys.readouterr().err
    store.close()
