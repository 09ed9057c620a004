"""TELEMETRY_STATUS from the buildings' published states, and its oadrPayloadResourceStatus
message (validated against the OpenADR 2.0b schema that openleadr ships)."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Any

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID
from openleadr.messaging import (
    create_message,
    parse_message,
    validate_xml_schema,
    validate_xml_signature,
)
from openleadr.utils import certificate_fingerprint
from signxml.exceptions import InvalidSignature

from edge_agent.net.wire import BuildingState
from leader_console.campus.link import CampusView
from leader_console.openadr.telemetry_status import (
    STATUS_TEMPLATE_NAME,
    building_status,
    is_status,
    register_template,
    stale_after_s,
    status_r_id,
)

NOW = 1.78e9


def state(sender: str, **changes: Any) -> BuildingState:
    base: dict[str, Any] = dict(
        sender=sender, seq=3, tick=7, campus_time_s=NOW, wall_time_s=NOW,
        comfort_index=0.51, comfort_rate=1e-5, input_effect=-2e-7, following=1.0,
        temperature_c=24.3, power_kw=221.0, ramp_kw_per_s=-0.4, measured_comfort_index=0.5)
    return BuildingState(**{**base, **changes})


def test_online_and_manual_override_from_the_states() -> None:
    view = CampusView()
    view.states = {"B0": state("B0"), "B3": state("B3", fault="override", following=0.0),
                   "B4": state("B4", fault="timeout", following=0.0),
                   "B5": state("B5", fault="override", following=0.0)}
    view.arrived = {"B0": NOW - 1.0, "B3": NOW - 2.0, "B4": NOW - 2.0, "B5": NOW - 60.0}
    stale = stale_after_s(5.0, 1.0)
    assert stale == 15.0 and stale_after_s(5.0, 100.0) == 10.0
    status = {b: building_status(view, b, stale, NOW) for b in ("B0", "B1", "B3", "B4", "B5")}
    assert status["B0"].as_payload() == {"online": True, "manual_override": False}
    assert status["B1"].as_payload() == {"online": False, "manual_override": False}  # unheard
    assert status["B3"].as_payload() == {"online": True, "manual_override": True}
    assert status["B4"].as_payload() == {"online": True, "manual_override": False}  # a fault
    assert status["B5"].as_payload() == {"online": False, "manual_override": False}  # stale
    assert is_status(status["B3"].as_payload()) and not is_status(231.5)


def test_the_status_report_is_valid_oadr_and_reads_back() -> None:
    register_template()
    register_template()  # once is enough; twice changes nothing
    when = datetime.fromtimestamp(NOW, UTC)
    intervals = [{"dtstart": when, "r_id": status_r_id("ucr", b), "online": True,
                  "manual_override": b == "B3"} for b in ("B0", "B3")]
    message = create_message(
        STATUS_TEMPLATE_NAME.removesuffix(".xml"), ven_id="ven-1", request_id="req-1",
        report_id="rep-1", report_request_id="rr-1", report_specifier_id="ucr-status",
        intervals=intervals, dtstart=when, created=when, disable_signature=True)
    validate_xml_schema(message.encode())  # raises on a message the 2.0b schema refuses
    kind, payload = parse_message(message.encode())
    assert kind == "oadrUpdateReport"
    report = payload["reports"][0]
    assert report["report_name"] == "TELEMETRY_STATUS"
    assert report["report_request_id"] == "rr-1"
    read = {i["report_payload"]["r_id"]: i["report_payload"]["payload_resource_status"]
            for i in report["intervals"]}
    assert read == {"ucr-B0-status": {"online": True, "manual_override": False},
                    "ucr-B3-status": {"online": True, "manual_override": True}}


def test_the_status_report_is_signed_as_openleadr_signs_its_own() -> None:
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "ven")])
    now = datetime.now(UTC)
    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name)
            .public_key(key.public_key()).serial_number(1).not_valid_before(now)
            .not_valid_after(now + timedelta(days=1)).sign(key, hashes.SHA256()))
    cert_pem = cert.public_bytes(serialization.Encoding.PEM)
    key_pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                serialization.NoEncryption())
    register_template()
    when = datetime.fromtimestamp(NOW, UTC)
    message = create_message(
        STATUS_TEMPLATE_NAME.removesuffix(".xml"), cert=cert_pem, key=key_pem,
        ven_id="ven-1", request_id="req-1", report_id="rep-1", report_request_id="rr-1",
        report_specifier_id="ucr-status", dtstart=when, created=when,
        intervals=[{"dtstart": when, "r_id": "ucr-B3-status", "online": True,
                    "manual_override": True}])
    tree = validate_xml_schema(message.encode())
    validate_xml_signature(tree, cert_fingerprint=certificate_fingerprint(cert_pem))  # raises
    # a status altered after signing fails the check
    forged = message.replace("<oadr:oadrManualOverride>true", "<oadr:oadrManualOverride>false")
    assert forged != message
    with pytest.raises(InvalidSignature):
        validate_xml_signature(validate_xml_schema(forged.encode()),
                               cert_fingerprint=certificate_fingerprint(cert_pem))
