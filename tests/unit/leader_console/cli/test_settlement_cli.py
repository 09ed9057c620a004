"""leader-console simulate --history-days, baseline, settle and the plan's predicted credit."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest
from campus_time import at

from leader_console.cli import main


@pytest.fixture(scope="module")
def history(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One simulated history of 11 business days for the module (the tests only read it):
    2026-07-03, the observed Independence Day, is not a business day."""
    path = tmp_path_factory.mktemp("history") / "ucr-campus-meter.sqlite"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["simulate", "--history-days", "11", "--event-date", "2026-07-15",
                     "--history", str(path)]) == 0
    assert "15840 intervals of 1 min, 2026-06-30 to 2026-07-15" in out.getvalue()
    return path


def test_simulate_refuses_to_overwrite_a_history(history: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--history-days", "3", "--event-date", "2026-07-15",
                 "--history", str(history)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "already holds 15840 intervals" in err


def test_baseline_and_settle_commands(history: Path, tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    log = ["--log", str(tmp_path / "decisions.jsonl")]
    assert main(["baseline", "--event", "2026-07-15", "16:00-17:00", "--history", str(history),
                 "--json", *log]) == 0
    result = json.loads(capsys.readouterr().out)
    assert len(result["selected_days"]) == 10 and len(result["baseline_kw"]) == 60
    assert 0.8 <= result["adjustment"] <= 1.2
    assert main(["settle", "2026-07-15", "16:00-17:00", "--history", str(history),
                 "--method", "pjm-high4of5", "--json", *log]) == 0
    settled = json.loads(capsys.readouterr().out)
    assert [i["start"] for i in settled["intervals"]] == ["16:00:00", "16:15:00", "16:30:00",
                                                          "16:45:00"]
    # the history records what the leader followed, as the campus meter does
    assert settled["commitment_source"] == "the meter history: what the leader followed (plan v1)"
    assert settled["totals"]["committed_kwh"] == pytest.approx(300.0 * 57.5 / 60.0)
    # Scenario A sheds 300 kW (5 min ramp in): the credit is near it on a day like the others
    assert 240.0 < settled["totals"]["mean_credited_kw"] < 320.0
    assert main(["settle", "2026-07-15", "16:00-17:00", "--history", str(history), *log]) == 0
    assert "mean credited reduction" in capsys.readouterr().out


@pytest.mark.parametrize(("args", "message"), [
    (["settle", "2026-08-03", "16:00-17:00"], "outside the history (2026-06-30 to 2026-07-15; "),
    (["settle", "2026-07-02", "16:00-17:00"], "caiso-10in10 needs 10 similar days before "
                                              "2026-07-02 within 45 days; the history has 2"),
    (["settle", "2026-07-15"], "EVENT is an OpenADR event id or DATE HH:MM-HH:MM"),
    (["settle", "evt-7"], "no VEN store at"),
    (["baseline", "--event", "2026-07-15", "16-17"], "expected a time of day"),
])
def test_bad_requests_are_one_line_errors(history: Path, tmp_path: Path, args: list[str],
                                          message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*args, "--history", str(history), "--log", str(tmp_path / "d.jsonl")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


def test_no_history_is_a_one_line_error(tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["settle", "2026-07-15", "16:00-17:00", "--history",
                 str(tmp_path / "none.sqlite")]) == 2
    assert "no meter history at" in capsys.readouterr().err


def test_plan_shows_the_predicted_credit_only_with_a_history(
        history: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["plan", "--scenario", "A", "--history", str(tmp_path / "none.sqlite")]) == 0
    without = capsys.readouterr().out
    assert "credited" not in without
    assert main(["plan", "--scenario", "A", "--history", str(history), "--date",
                 "2026-07-15", "--json"]) == 0
    credit = json.loads(capsys.readouterr().out)["credit"]
    assert credit["method"] == "caiso-10in10" and credit["baseline_days"] == 10
    # the settlement rule on a day like its neighbours credits within 5 % of the model
    assert abs(credit["credited_kw"] - credit["model_reduction_kw"]) \
        < 0.05 * credit["model_reduction_kw"]
    assert main(["plan", "--scenario", "A", "--history", str(history), "--date",
                 "2026-07-03"]) == 0
    assert "predicted credited reduction unavailable" in capsys.readouterr().out


@pytest.mark.parametrize("command", ["baseline", "settle", "simulate", "plan", "start", "revise"])
def test_help_of_every_command_with_history_options(command: str,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    assert "--history FILE" in capsys.readouterr().out


def test_settle_an_openadr_event_of_the_ven_store(history: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    from leader_console.openadr.signals import OadrEvent, RequestInterval
    from leader_console.openadr.store import VenStore

    start = at("16:00")  # the campus's local 16:00
    event = OadrEvent(event_id="evt-9", modification_number=0, status="far",
                      signal_name="LOAD_DISPATCH", signal_type="delta",
                      intervals=(RequestInterval(start_s=start, duration_s=3600.0,
                                                 payload=-300.0, reduce_kw=300.0),),
                      start_s=start, duration_s=3600.0, response_required=True)
    path = tmp_path / "ucr-campus-ven.sqlite"
    store = VenStore(path)
    try:
        store.record_event("evt-9", 0, event=event, request_id="r1", status="pending")
    finally:
        store.close()
    args = ["settle", "evt-9", "--history", str(history), "--ven-store", str(path), "--json",
            "--log", str(tmp_path / "d.jsonl")]
    assert main(args) == 0
    pending = json.loads(capsys.readouterr().out)
    assert pending["event"] == "2026-07-15 16:00-17:00"
    assert pending["commitment_source"].startswith("unknown") and \
        pending["totals"]["committed_kwh"] is None
    store = VenStore(path)
    try:
        store.add_response("evt-9", 0, "optIn", who="fm", automatic=False, reason="test",
                           commit_kw=250.0, status="opted-in")
    finally:
        store.close()
    assert main(args) == 0
    settled = json.loads(capsys.readouterr().out)
    assert settled["commitment_source"] == "VEN event evt-9: 250 kW committed by fm"
    assert [i["commitment_kw"] for i in settled["intervals"]] == [250.0] * 4
    assert settled["totals"]["committed_kwh"] == pytest.approx(250.0)
    assert main(["settle", "evt-404", *args[2:]]) == 2
    assert "no event 'evt-404' in the VEN store" in capsys.readouterr().err
