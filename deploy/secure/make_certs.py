"""Test CA, certificates and zenoh configurations of the campus's secure profile (openssl).

    python deploy/secure/make_certs.py --out /etc/campus-dr/tls --campus deploy/campus.toml \\
        --host campus-router.local --host 10.0.0.1

makes in ``--out``:

- ``ca.pem``/``ca.key``: a test certificate authority (EC P-256, 10 years; keep the key
  offline, or use your organisation's CA and only the per-host steps);
- ``<id>.pem``/``<id>.key`` with common name ``<id>``: the router (``router``, a server
  certificate for ``localhost``, 127.0.0.1 and every ``--host``), the console (``console``),
  the campus meter (``meter``) and every building of the campus file (``B0`` … ``B5``), each a
  client certificate;
- ``router.json5``: TLS listener with mutual authentication and the access control of
  ``deploy/secure/router.json5`` rendered for the campus's buildings;
- ``<id>.json5``: each identity's client configuration (its certificate and key, the CA).

The router trusts only certificates of ``ca.pem``; its access control tells identities by their
certificate's common name: only ``console`` may put ``dr/*/leader/plan``, only ``meter``
``dr/*/meter/campus``, only building X ``dr/*/building/X/**`` (and its liveliness token).
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))

from edge_agent.config import DEFAULT_CAMPUS, load_campus  # noqa: E402

DAYS = 3650


def openssl(*args: str) -> None:
    result = subprocess.run(["openssl", *args], capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise SystemExit(f"openssl {' '.join(args)}: {result.stderr.strip()}")


def make_ca(out: Path, name: str) -> None:
    openssl("genpkey", "-algorithm", "EC", "-pkeyopt", "ec_paramgen_curve:P-256",
            "-out", str(out / "ca.key"))
    openssl("req", "-x509", "-new", "-key", str(out / "ca.key"), "-sha256", "-days", str(DAYS),
            "-subj", f"/O=campus-dr/CN={name}", "-out", str(out / "ca.pem"),
            "-addext", "basicConstraints=critical,CA:TRUE",
            "-addext", "keyUsage=critical,keyCertSign,cRLSign")


def make_leaf(out: Path, name: str, server_hosts: list[str] | None) -> None:
    key, csr, pem = out / f"{name}.key", out / f"{name}.csr", out / f"{name}.pem"
    openssl("genpkey", "-algorithm", "EC", "-pkeyopt", "ec_paramgen_curve:P-256",
            "-out", str(key))
    openssl("req", "-new", "-key", str(key), "-subj", f"/O=campus-dr/CN={name}",
            "-out", str(csr))
    if server_hosts is not None:
        alt = ",".join(f"IP:{h}" if h.replace(".", "").isdigit() or ":" in h else f"DNS:{h}"
                       for h in server_hosts)
        usage = f"extendedKeyUsage=serverAuth,clientAuth\nsubjectAltName={alt}\n"
    else:
        usage = f"extendedKeyUsage=clientAuth\nsubjectAltName=DNS:{name}\n"
    with tempfile.NamedTemporaryFile("w", suffix=".ext", delete=False) as ext:
        ext.write("basicConstraints=critical,CA:FALSE\n"
                  "keyUsage=critical,digitalSignature,keyEncipherment\n" + usage)
    try:
        openssl("x509", "-req", "-in", str(csr), "-CA", str(out / "ca.pem"),
                "-CAkey", str(out / "ca.key"), "-CAcreateserial", "-days", str(DAYS),
                "-sha256", "-extfile", ext.name, "-out", str(pem))
    finally:
        Path(ext.name).unlink()
        csr.unlink()
    key.chmod(0o600)


def tls_block(out: Path, name: str, listen: bool) -> dict[str, object]:
    block: dict[str, object] = {
        "root_ca_certificate": str(out / "ca.pem"),
        "enable_mtls": True,
        "connect_certificate": str(out / f"{name}.pem"),
        "connect_private_key": str(out / f"{name}.key"),
        "verify_name_on_connect": True,
    }
    if listen:
        block["listen_certificate"] = str(out / f"{name}.pem")
        block["listen_private_key"] = str(out / f"{name}.key")
    return block


def access_control(buildings: list[str]) -> dict[str, object]:
    """Default deny; every authenticated identity may subscribe and receive; each may put only
    its own keys."""
    everything = ["dr/**"]
    rules: list[dict[str, object]] = [
        {"id": "subscribe", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber",
                      "liveliness_query"], "key_exprs": everything},
        {"id": "deliver", "permission": "allow", "flows": ["egress"],
         "messages": ["put", "delete", "liveliness_token"], "key_exprs": everything},
        {"id": "plan", "permission": "allow", "flows": ["ingress"], "messages": ["put"],
         "key_exprs": ["dr/*/leader/plan"]},
        {"id": "meter", "permission": "allow", "flows": ["ingress"], "messages": ["put"],
         "key_exprs": ["dr/*/meter/campus"]},
    ]
    subjects: list[dict[str, object]] = [
        {"id": "console", "cert_common_names": ["console"]},
        {"id": "meter", "cert_common_names": ["meter"]},
        {"id": "anyone", "cert_common_names": ["console", "meter", *buildings]},
    ]
    policies: list[dict[str, object]] = [
        {"id": "everyone listens", "rules": ["subscribe", "deliver"], "subjects": ["anyone"]},
        {"id": "console plans", "rules": ["plan"], "subjects": ["console"]},
        {"id": "meter meters", "rules": ["meter"], "subjects": ["meter"]},
    ]
    for b in buildings:
        rules.append({"id": f"own {b}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put", "delete", "liveliness_token"],
                      "key_exprs": [f"dr/*/building/{b}/**"]})
        subjects.append({"id": f"building {b}", "cert_common_names": [b]})
        policies.append({"id": f"{b} publishes its own", "rules": [f"own {b}"],
                         "subjects": [f"building {b}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def router_config(out: Path, buildings: list[str], listen: list[str]) -> dict[str, object]:
    return {
        "mode": "router",
        "listen": {"endpoints": listen},
        "connect": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
        "transport": {"link": {"protocols": ["tls"], "tls": tls_block(out, "router", True)}},
        "access_control": access_control(buildings),
    }


def client_config(out: Path, name: str, connect: list[str]) -> dict[str, object]:
    return {
        "mode": "client",
        "connect": {"endpoints": connect},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"protocols": ["tls"], "tls": tls_block(out, name, False)}},
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    parser.add_argument("--campus", type=Path, default=DEFAULT_CAMPUS, metavar="FILE")
    parser.add_argument("--host", action="append", default=[], metavar="NAME_OR_IP",
                        help="the router's host names and addresses (besides localhost, "
                             "127.0.0.1), repeatable")
    parser.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help="router endpoint (default tls/0.0.0.0:7447)")
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help="clients' endpoint (default tls/<first host or 127.0.0.1>:7447)")
    parser.add_argument("--ca-name", default="campus-dr test CA")
    args = parser.parse_args(argv)
    if shutil.which("openssl") is None:
        print("openssl is not installed", file=sys.stderr)
        return 2
    campus = load_campus(args.campus)
    out: Path = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    make_ca(out, args.ca_name)
    hosts = ["localhost", "127.0.0.1", *args.host]
    make_leaf(out, "router", hosts)
    identities = ["console", "meter", *campus.ids]
    for name in identities:
        make_leaf(out, name, None)
    listen = args.listen or ["tls/0.0.0.0:7447"]
    connect = args.connect or [f"tls/{(args.host or ['127.0.0.1'])[0]}:7447"]
    (out / "router.json5").write_text(json.dumps(router_config(out, list(campus.ids), listen),
                                                 indent=2))
    for name in identities:
        (out / f"{name}.json5").write_text(json.dumps(client_config(out, name, connect),
                                                      indent=2))
    print(f"CA, router, {', '.join(identities)} in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
