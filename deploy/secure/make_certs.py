"""Test CA, certificates and Zenoh configurations of the campus's secure profile (openssl).

    campus-certs --out /etc/campus-dr/tls --host campus-router.local        # one router
    campus-certs --out /etc/campus-dr/tls --router 10.0.0.1 --router 10.0.0.2  # two, meshed

Makes in --out the CA and, for every identity (the router or routers, console, meter, each
building of the campus file; common name = its id), a certificate, its key and its mTLS Zenoh
configuration, the routers' with the access control.  What each file is for:
docs/deploy.md, "3. Certificates and configurations"; the access control: docs/failsafe.md,
"Intruders".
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

from edge_agent.cli.args import add_version_argument
from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus

DAYS = 3650
DEFAULT_PORT = 7447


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


PLAN = "dr/*/leader/plan"
ACCEPTED = "dr/*/leader/accepted"  # the leader's queryable: the plan it follows
RELAYED = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
           "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def access_control(buildings: list[str], routers: list[str] | None = None,
                   leader: str | None = None) -> dict[str, object]:
    """Default deny; every authenticated identity may subscribe and receive; each may put only
    its own keys; ``leader`` (default the first building) answers on ``ACCEPTED``, ``console``
    asks there."""
    leader = leader or buildings[0]
    everything = ["dr/**"]
    # zenoh.ext's advanced publisher/subscriber of the plan (cache, history, publisher
    # detection) talk on <key>/@adv/**: a verbatim '@' chunk that no '**' matches
    plan_history = [PLAN, PLAN + "/@adv/**"]
    rules: list[dict[str, object]] = [
        {"id": "subscribe", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber",
                      "liveliness_query"], "key_exprs": everything + plan_history},
        # the router may hand anything it admitted to anyone
        {"id": "deliver", "permission": "allow", "flows": ["egress"],
         "messages": RELAYED, "key_exprs": everything + plan_history},
        # anyone may ask the plan's publisher for its history (late joiners, recovery)
        {"id": "history", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": plan_history},
        {"id": "plan", "permission": "allow", "flows": ["ingress"],
         "messages": ["put", "declare_queryable", "reply", "liveliness_token"],
         "key_exprs": plan_history},
        {"id": "meter", "permission": "allow", "flows": ["ingress"], "messages": ["put"],
         "key_exprs": ["dr/*/meter/campus"]},
        # a console started later asks the leader for its accepted plan (plan_channel.py)
        {"id": "ask accepted", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": [ACCEPTED]},
        {"id": "answer accepted", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_queryable", "reply"], "key_exprs": [ACCEPTED]},
    ]
    if routers:  # meshed routers relay what the other admitted; a router may do anything
        rules.append({"id": "relay", "permission": "allow", "flows": ["ingress", "egress"],
                      "messages": RELAYED, "key_exprs": everything + plan_history})
    subjects: list[dict[str, object]] = [
        {"id": "console", "cert_common_names": ["console"]},
        {"id": "meter", "cert_common_names": ["meter"]},
        {"id": "anyone", "cert_common_names": ["console", "meter", *buildings]},
    ]
    policies: list[dict[str, object]] = [
        {"id": "everyone listens", "rules": ["subscribe", "deliver", "history"],
         "subjects": ["anyone"]},
        {"id": "console plans", "rules": ["plan", "ask accepted"], "subjects": ["console"]},
        {"id": "the leader answers", "rules": ["answer accepted"],
         "subjects": [f"building {leader}"]},
        {"id": "meter meters", "rules": ["meter"], "subjects": ["meter"]},
    ]
    if routers:
        subjects.append({"id": "routers", "cert_common_names": routers})
        policies.append({"id": "routers relay", "rules": ["relay"], "subjects": ["routers"]})
    for b in buildings:
        rules.append({"id": f"own {b}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put", "delete", "liveliness_token"],
                      "key_exprs": [f"dr/*/building/{b}/**"]})
        subjects.append({"id": f"building {b}", "cert_common_names": [b]})
        policies.append({"id": f"{b} publishes its own", "rules": [f"own {b}"],
                         "subjects": [f"building {b}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def router_config(out: Path, buildings: list[str], listen: list[str], name: str = "router",
                  connect: list[str] | None = None, routers: list[str] | None = None,
                  leader: str | None = None) -> dict[str, object]:
    """``connect``: the other routers of a mesh (``routers``: all their names)."""
    return {
        "mode": "router",
        "listen": {"endpoints": listen},
        "connect": {"endpoints": connect or []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
        "transport": {"link": {"protocols": ["tls"], "tls": tls_block(out, name, True)}},
        "access_control": access_control(buildings, routers, leader),
    }


def client_config(out: Path, name: str, connect: list[str]) -> dict[str, object]:
    return {
        "mode": "client",
        "connect": {"endpoints": connect},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"protocols": ["tls"], "tls": tls_block(out, name, False)}},
    }


def parse_router(text: str) -> tuple[str, int]:
    """``HOST[:PORT]`` (port 7447 by default; IPv6 in brackets)."""
    if text.startswith("["):
        host, _, rest = text[1:].partition("]")
        return host, int(rest[1:]) if rest.startswith(":") else DEFAULT_PORT
    host, _, port = text.partition(":")
    return host, int(port) if port else DEFAULT_PORT


def endpoint(host: str, port: int) -> str:
    return f"tls/[{host}]:{port}" if ":" in host else f"tls/{host}:{port}"


def write_json(path: Path, data: dict[str, object]) -> None:
    path.write_text(json.dumps(data, indent=2))
    path.chmod(0o644)


def write_mesh(out: Path, campus_ids: list[str], identities: list[str], routers: list[str],
               extra_hosts: list[str], listen: list[str] | None, leader: str | None = None
               ) -> list[str]:
    """``router-1`` … ``router-N`` meshed (each connects to the others, all listen), every
    client listing every router; returns the router names."""
    addresses = [parse_router(r) for r in routers]
    names = [f"router-{i + 1}" for i in range(len(addresses))]
    for name, (host, _) in zip(names, addresses, strict=True):
        make_leaf(out, name, ["localhost", "127.0.0.1", host, *extra_hosts])
    endpoints = [endpoint(h, p) for h, p in addresses]
    for i, (name, (_, port)) in enumerate(zip(names, addresses, strict=True)):
        others = [e for j, e in enumerate(endpoints) if j != i]
        write_json(out / f"{name}.json5", router_config(
            out, campus_ids, listen or [f"tls/0.0.0.0:{port}"], name, others, names, leader))
    for i, name in enumerate(identities):
        # every client lists every router, starting with a different one (identity i with
        # router i mod N), so the load spreads and the mesh carries traffic all the time
        first = i % len(endpoints)
        write_json(out / f"{name}.json5",
                   client_config(out, name, endpoints[first:] + endpoints[:first]))
    return names


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="campus-certs", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_version_argument(parser)
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    parser.add_argument("--campus", type=Path, default=DEFAULT_CAMPUS, metavar="FILE")
    parser.add_argument("--router", action="append", default=[], metavar="HOST[:PORT]",
                        help="a router of a mesh, repeatable: router-1, router-2, … each "
                             "listening on PORT (default 7447) and connecting to the others; "
                             "every client lists them all (default: one router, 'router')")
    parser.add_argument("--host", action="append", default=[], metavar="NAME_OR_IP",
                        help="more names and addresses for the router certificates (besides "
                             "localhost, 127.0.0.1 and each --router), repeatable")
    parser.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help="router endpoint (default tls/0.0.0.0:7447, or each --router's "
                             "port)")
    parser.add_argument("--connect", action="append", metavar="ENDPOINT",
                        help="clients' endpoint without --router (default tls/<first host or "
                             "127.0.0.1>:7447)")
    parser.add_argument("--ca-name", default="campus-dr test CA")
    args = parser.parse_args(argv)
    if shutil.which("openssl") is None:
        print("openssl is not installed", file=sys.stderr)
        return 2
    try:
        for text in args.router:
            parse_router(text)
    except ValueError:
        print(f"--router: HOST[:PORT] expected, got {args.router}", file=sys.stderr)
        return 2
    campus = load_campus(args.campus)
    out: Path = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    make_ca(out, args.ca_name)
    identities = ["console", "meter", *campus.ids]
    for name in identities:
        make_leaf(out, name, None)
    if args.router:
        names = write_mesh(out, list(campus.ids), identities, args.router, args.host,
                           args.listen, campus.leader)
        print(f"CA, {', '.join(names)} (meshed), {', '.join(identities)} in {out}")
        return 0
    make_leaf(out, "router", ["localhost", "127.0.0.1", *args.host])
    listen = args.listen or ["tls/0.0.0.0:7447"]
    connect = args.connect or [f"tls/{(args.host or ['127.0.0.1'])[0]}:7447"]
    write_json(out / "router.json5", router_config(out, list(campus.ids), listen,
                                                   leader=campus.leader))
    for name in identities:
        write_json(out / f"{name}.json5", client_config(out, name, connect))
    print(f"CA, router, {', '.join(identities)} in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
