"""The VEN against a VTN as OpenADR 2.0b requires it in production: mutual TLS (client
certificates under one CA) and XML signatures checked both ways, on loopback.

A real openleadr VTN in this process, the VEN (`leader-console ven --cert --key --vtn-ca
--vtn-fingerprint`) as a process, no campus: an event arrives, nobody answers and there is no
campus to preview it with, so the VEN opts out at the deadline — a signed answer the VTN
accepts. A VEN given the
wrong VTN fingerprint refuses every VTN message and never registers.
"""

from __future__ import annotations

import asyncio
import ipaddress
import threading
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Any

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID
from openleadr import OpenADRServer, objects, utils
from openleadr.service.vtn_service import VTNService
from support import PY, processes

from edge_agent.net.session import free_port
from leader_console.openadr.store import VenStore

pytestmark = pytest.mark.integration
VEN_ID = "ven-tls"


def issue(directory: Path, name: str, ca: tuple[Any, Any] | None, ip: str | None = None
          ) -> tuple[Path, Path, Any, Any]:
    """A key and a certificate (the CA's own if ``ca`` is None), as PEM files."""
    key = ec.generate_private_key(ec.SECP256R1())
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    issuer_cert, issuer_key = ca if ca is not None else (None, key)
    now = datetime.now(UTC)
    builder = (x509.CertificateBuilder().subject_name(subject)
               .issuer_name(issuer_cert.subject if issuer_cert is not None else subject)
               .public_key(key.public_key()).serial_number(x509.random_serial_number())
               .not_valid_before(now - timedelta(minutes=5))
               .not_valid_after(now + timedelta(days=1))
               .add_extension(x509.BasicConstraints(ca=ca is None, path_length=None),
                              critical=True))
    if ip is not None:
        builder = builder.add_extension(x509.SubjectAlternativeName(
            [x509.IPAddress(ipaddress.ip_address(ip))]), critical=False)
    cert = builder.sign(issuer_key, hashes.SHA256())
    cert_path, key_path = directory / f"{name}.pem", directory / f"{name}.key"
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    key_path.write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                           serialization.PrivateFormat.PKCS8,
                                           serialization.NoEncryption()))
    return cert_path, key_path, cert, key


@pytest.fixture
def restore_openleadr_globals() -> Any:
    """openleadr keeps the signing key and the VEN lookup on the VTNService class."""
    names = ("_create_message", "ven_lookup", "fingerprint_lookup", "verify_message_signatures")
    saved = {name: VTNService.__dict__[name] for name in names if name in VTNService.__dict__}
    yield
    for name in names:
        if name in saved:
            setattr(VTNService, name, saved[name])
        elif name in VTNService.__dict__:
            delattr(VTNService, name)


def test_ven_over_mutual_tls_with_signed_messages(tmp_path: Path,
                                                  restore_openleadr_globals: Any) -> None:
    ca_pem, _, ca_cert, ca_key = issue(tmp_path, "ca", None)
    vtn_pem, vtn_key, _, _ = issue(tmp_path, "vtn", (ca_cert, ca_key), ip="127.0.0.1")
    ven_pem, ven_key, _, _ = issue(tmp_path, "ven", (ca_cert, ca_key))
    ven_fingerprint = utils.certificate_fingerprint(ven_pem.read_text())
    vtn_fingerprint = utils.certificate_fingerprint(vtn_pem.read_text())
    answers: list[tuple[str, str]] = []
    port = free_port()
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()

    def call(coroutine: Any) -> Any:
        return asyncio.run_coroutine_threadsafe(coroutine, loop).result(20)

    async def make() -> OpenADRServer:
        def ven_lookup(ven_id: str) -> dict[str, str]:
            return {"ven_id": VEN_ID, "ven_name": "campus", "fingerprint": ven_fingerprint,
                    "registration_id": "reg-tls"} if ven_id == VEN_ID else {}

        async def register(registration_info: dict[str, Any]) -> tuple[str, str] | bool:
            if registration_info.get("fingerprint") != ven_fingerprint:
                return False
            return VEN_ID, "reg-tls"

        server = OpenADRServer(vtn_id="UTILITY-VTN", http_host="127.0.0.1", http_port=port,
                               cert=str(vtn_pem), key=str(vtn_key), http_cert=str(vtn_pem),
                               http_key=str(vtn_key), http_ca_file=str(ca_pem),
                               ven_lookup=ven_lookup, show_fingerprint=False,
                               requested_poll_freq=timedelta(seconds=0.5))
        server.add_handler("on_create_party_registration", register)
        await server.run()
        return server

    server = call(make())
    url = f"https://127.0.0.1:{port}/OpenADR2/Simple/2.0b"
    try:
        with processes(tmp_path) as procs:
            def ven(name: str, fingerprint: str) -> None:
                procs.start(name, [PY, "-m", "leader_console.cli", "ven", "--vtn-url", url,
                                   "--ven-name", "campus", "--ven-id", VEN_ID,
                                   "--cert", str(ven_pem), "--key", str(ven_key),
                                   "--vtn-ca", str(ca_pem), "--vtn-fingerprint", fingerprint,
                                   "--store", str(tmp_path / f"{name}.sqlite"),
                                   "--log", str(tmp_path / f"{name}.jsonl"),
                                   "--max-backoff", "1s", "--zenoh-mode", "peer"])
            ven("ven", vtn_fingerprint)
            ven("impostor", "00:11:22:33:44:55:66:77:88:99")
            wait_for(lambda: "registered with" in procs.log("ven"), 60.0, procs, "ven")
            start = datetime.now(UTC) + timedelta(seconds=10)  # a VTN drops finished events

            async def add() -> None:
                server.add_event(ven_id=VEN_ID, signal_name="LOAD_DISPATCH",
                                 signal_type="delta", event_id="T1",
                                 intervals=[objects.Interval(dtstart=start,
                                                             duration=timedelta(seconds=30),
                                                             signal_payload=-100.0)],
                                 callback=lambda ven_id, event_id, opt_type:
                                 answers.append((event_id, opt_type)))
            call(add())
            wait_for(lambda: answers, 90.0, procs, "ven")
            # the VEN marks the answer sent once the VTN's reply is back: not before it stops
            wait_for(lambda: sent(tmp_path / "ven.sqlite"), 30.0, procs, "ven")
            wait_for(lambda: "VTN unreachable (refused: invalid answer" in
                     procs.log("impostor"), 60.0, procs, "impostor")
            impostor_log = procs.log("impostor")
            ven_log = procs.log("ven")
    finally:
        call(server.stop())
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5)
    assert answers == [("T1", "optOut")]
    store = VenStore(tmp_path / "ven.sqlite")
    try:
        response = store.response("T1", 0)
        assert response is not None and response.who == "ven" and response.automatic
        assert response.sent_s is not None and "no preview by the deadline" in response.reason
    finally:
        store.close()
    assert ven_fingerprint in ven_log  # printed for the utility
    assert "registered with" not in impostor_log
    assert impostor_log.count("FingerprintMismatch") == 1  # one line, however many tries


def sent(store_path: Path) -> bool:
    """The store holds T1's answer as sent."""
    store = VenStore(store_path)
    try:
        response = store.response("T1", 0)
        return response is not None and response.sent_s is not None
    finally:
        store.close()


def wait_for(predicate: Any, timeout_s: float, procs: Any, name: str) -> None:
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out; {name} log:\n{procs.log(name)[-3000:]}")
