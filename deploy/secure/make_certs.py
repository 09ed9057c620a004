"""Test CA, certificates and Zenoh configurations of the campus's secure profile (openssl).

    campus-certs --out /etc/campus-dr/tls --host campus-router.local        # one router
    campus-certs --out /etc/campus-dr/tls --router 10.0.0.1 --router 10.0.0.2  # two, meshed
    campus-certs --out tls --router 10.0.0.1 --router 10.0.0.2 \
        --campus north.toml --campus south.toml                  # a portfolio on one mesh

Makes in --out the CA and, for every identity (the router or routers, console, meter, each
building of the campus file), a certificate, its key and its mTLS Zenoh configuration, the
routers' with the access control.  A client's common name names its campus,
``<campus>.<id>`` (``ucr-campus.B0``), and the access control grants it only its campus's keys
``dr/<campus>/…``: campuses of a portfolio share the routers and are kept apart by them.  With
one campus the clients' files are ``<id>.pem/.key/.json5`` in --out; with several, in
``--out/<campus>/``.  What each file is for: docs/deploy.md, "3. Certificates and
configurations"; the access control: docs/failsafe.md, "Intruders".
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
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


def make_leaf(out: Path, name: str, server_hosts: list[str] | None, ca_dir: Path | None = None,
              common_name: str | None = None) -> None:
    """``out/<name>.pem`` and ``.key``, signed by the CA of ``ca_dir`` (default ``out``), with
    the common name ``common_name`` (default ``name``)."""
    ca_dir = ca_dir or out
    common_name = common_name or name
    key, csr, pem = out / f"{name}.key", out / f"{name}.csr", out / f"{name}.pem"
    openssl("genpkey", "-algorithm", "EC", "-pkeyopt", "ec_paramgen_curve:P-256",
            "-out", str(key))
    openssl("req", "-new", "-key", str(key), "-subj", f"/O=campus-dr/CN={common_name}",
            "-out", str(csr))
    if server_hosts is not None:
        alt = ",".join(f"IP:{h}" if h.replace(".", "").isdigit() or ":" in h else f"DNS:{h}"
                       for h in server_hosts)
        usage = f"extendedKeyUsage=serverAuth,clientAuth\nsubjectAltName={alt}\n"
    else:
        usage = f"extendedKeyUsage=clientAuth\nsubjectAltName=DNS:{common_name}\n"
    with tempfile.NamedTemporaryFile("w", suffix=".ext", delete=False) as ext:
        ext.write("basicConstraints=critical,CA:FALSE\n"
                  "keyUsage=critical,digitalSignature,keyEncipherment\n" + usage)
    try:
        openssl("x509", "-req", "-in", str(csr), "-CA", str(ca_dir / "ca.pem"),
                "-CAkey", str(ca_dir / "ca.key"), "-CAcreateserial", "-days", str(DAYS),
                "-sha256", "-extfile", ext.name, "-out", str(pem))
    finally:
        Path(ext.name).unlink()
        csr.unlink()
    key.chmod(0o600)


def tls_block(out: Path, name: str, listen: bool, ca_dir: Path | None = None
              ) -> dict[str, object]:
    block: dict[str, object] = {
        "root_ca_certificate": str((ca_dir or out) / "ca.pem"),
        "enable_mtls": True,
        "connect_certificate": str(out / f"{name}.pem"),
        "connect_private_key": str(out / f"{name}.key"),
        "verify_name_on_connect": True,
    }
    if listen:
        block["listen_certificate"] = str(out / f"{name}.pem")
        block["listen_private_key"] = str(out / f"{name}.key")
    return block


RELAYED = ["put", "delete", "declare_subscriber", "query", "declare_queryable", "reply",
           "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


@dataclass(frozen=True)
class CampusIdentities:
    """The identities of one campus: its console, its meter and its buildings."""

    name: str
    buildings: tuple[str, ...]
    leader: str

    @property
    def identities(self) -> tuple[str, ...]:
        return ("console", "meter", *self.buildings)

    def common_name(self, identity: str) -> str:
        """The certificate's common name: the identity of this campus, ``ucr-campus.B0``."""
        return f"{self.name}.{identity}"


def access_control(campuses: Sequence[CampusIdentities], routers: list[str] | None = None
                   ) -> dict[str, object]:
    """Default deny; each campus's identities may subscribe to and receive its own keys
    ``dr/<campus>/**`` only; each may put only its own keys; the campus's leader answers on its
    ``leader/accepted``, its console asks there and plans."""
    rules: list[dict[str, object]] = []
    subjects: list[dict[str, object]] = []
    policies: list[dict[str, object]] = []
    for campus in campuses:
        _campus_rules(campus, rules, subjects, policies)
    if routers:  # meshed routers relay what the other admitted; a router may do anything
        rules.append({"id": "relay", "permission": "allow", "flows": ["ingress", "egress"],
                      "messages": RELAYED, "key_exprs": ["dr/**"]})
        subjects.append({"id": "routers", "cert_common_names": routers})
        policies.append({"id": "routers relay", "rules": ["relay"], "subjects": ["routers"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


def _campus_rules(campus: CampusIdentities, rules: list[dict[str, object]],
                  subjects: list[dict[str, object]], policies: list[dict[str, object]]) -> None:
    c, cn = campus.name, campus.common_name
    everything = [f"dr/{c}/**"]
    plan, accepted = f"dr/{c}/leader/plan", f"dr/{c}/leader/accepted"
    # zenoh.ext's advanced publisher/subscriber of the plan (cache, history, publisher
    # detection) talk on <key>/@adv/**: a verbatim '@' chunk that no '**' matches
    plan_history = [plan, plan + "/@adv/**"]
    rules += [
        {"id": f"{c} subscribe", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_subscriber", "declare_liveliness_subscriber",
                      "liveliness_query"], "key_exprs": everything + plan_history},
        # the router may hand anything of the campus it admitted to the campus's identities
        {"id": f"{c} deliver", "permission": "allow", "flows": ["egress"],
         "messages": RELAYED, "key_exprs": everything + plan_history},
        # anyone of the campus may ask the plan's publisher for its history (late joiners)
        {"id": f"{c} history", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": plan_history},
        {"id": f"{c} plan", "permission": "allow", "flows": ["ingress"],
         "messages": ["put", "declare_queryable", "reply", "liveliness_token"],
         "key_exprs": plan_history},
        {"id": f"{c} meter", "permission": "allow", "flows": ["ingress"], "messages": ["put"],
         "key_exprs": [f"dr/{c}/meter/campus"]},
        # a console started later asks the leader for its accepted plan (plan_channel.py)
        {"id": f"{c} ask accepted", "permission": "allow", "flows": ["ingress"],
         "messages": ["query"], "key_exprs": [accepted]},
        {"id": f"{c} answer accepted", "permission": "allow", "flows": ["ingress"],
         "messages": ["declare_queryable", "reply"], "key_exprs": [accepted]},
    ]
    subjects += [
        {"id": f"{c} console", "cert_common_names": [cn("console")]},
        {"id": f"{c} meter", "cert_common_names": [cn("meter")]},
        {"id": f"{c} anyone", "cert_common_names": [cn(i) for i in campus.identities]},
    ]
    policies += [
        {"id": f"{c}: everyone listens", "rules": [f"{c} subscribe", f"{c} deliver",
                                                  f"{c} history"],
         "subjects": [f"{c} anyone"]},
        {"id": f"{c}: the console plans", "rules": [f"{c} plan", f"{c} ask accepted"],
         "subjects": [f"{c} console"]},
        {"id": f"{c}: the leader answers", "rules": [f"{c} answer accepted"],
         "subjects": [f"{c} building {campus.leader}"]},
        {"id": f"{c}: the meter meters", "rules": [f"{c} meter"], "subjects": [f"{c} meter"]},
    ]
    for b in campus.buildings:
        rules.append({"id": f"{c} own {b}", "permission": "allow", "flows": ["ingress"],
                      "messages": ["put", "delete", "liveliness_token"],
                      "key_exprs": [f"dr/{c}/building/{b}/**"]})
        subjects.append({"id": f"{c} building {b}", "cert_common_names": [cn(b)]})
        policies.append({"id": f"{c}: {b} publishes its own", "rules": [f"{c} own {b}"],
                         "subjects": [f"{c} building {b}"]})


def router_config(out: Path, campuses: Sequence[CampusIdentities], listen: list[str],
                  name: str = "router", connect: list[str] | None = None,
                  routers: list[str] | None = None) -> dict[str, object]:
    """``connect``: the other routers of a mesh (``routers``: all their names)."""
    return {
        "mode": "router",
        "listen": {"endpoints": listen},
        "connect": {"endpoints": connect or []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
        "transport": {"link": {"protocols": ["tls"], "tls": tls_block(out, name, True)}},
        "access_control": access_control(campuses, routers),
    }


def client_config(out: Path, name: str, connect: list[str], ca_dir: Path | None = None
                  ) -> dict[str, object]:
    return {
        "mode": "client",
        "connect": {"endpoints": connect},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"protocols": ["tls"],
                               "tls": tls_block(out, name, False, ca_dir)}},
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


def client_dir(out: Path, campus: CampusIdentities, portfolio: bool) -> Path:
    """Where a campus's client files go: --out itself for one campus, --out/<campus>/ for
    each campus of a portfolio."""
    return out / campus.name if portfolio else out


def write_clients(out: Path, campuses: Sequence[CampusIdentities], endpoints: list[str]
                  ) -> None:
    """Every client's certificate and configuration; with several routers every client
    lists them all, starting with a different one (identity i with router i mod N), so the
    load spreads and the mesh carries traffic all the time."""
    portfolio = len(campuses) > 1
    for campus in campuses:
        where = client_dir(out, campus, portfolio)
        where.mkdir(parents=True, exist_ok=True)
        for i, name in enumerate(campus.identities):
            make_leaf(where, name, None, ca_dir=out, common_name=campus.common_name(name))
            first = i % len(endpoints)
            write_json(where / f"{name}.json5", client_config(
                where, name, endpoints[first:] + endpoints[:first], ca_dir=out))


def write_mesh(out: Path, campuses: Sequence[CampusIdentities], routers: list[str],
               extra_hosts: list[str], listen: list[str] | None) -> list[str]:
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
            out, campuses, listen or [f"tls/0.0.0.0:{port}"], name, others, names))
    write_clients(out, campuses, endpoints)
    return names


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="campus-certs", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_version_argument(parser)
    parser.add_argument("--out", type=Path, required=True, metavar="DIR")
    parser.add_argument("--campus", type=Path, action="append", metavar="FILE",
                        help="campus file, repeatable: several campuses (a portfolio) on the "
                             "same routers, each kept to its own keys (default: the embedded "
                             "campus)")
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
    campuses = [CampusIdentities(c.name, tuple(c.ids), c.leader)
                for c in (load_campus(f) for f in args.campus or [DEFAULT_CAMPUS])]
    names_seen = [c.name for c in campuses]
    if len(set(names_seen)) != len(names_seen):
        print(f"--campus: two campus files with the same name ({', '.join(names_seen)}): "
              f"the name keeps their keys apart", file=sys.stderr)
        return 2
    out: Path = args.out.resolve()
    out.mkdir(parents=True, exist_ok=True)
    make_ca(out, args.ca_name)
    clients = ", ".join(f"{c.name}: {' '.join(c.identities)}" for c in campuses)
    if args.router:
        names = write_mesh(out, campuses, args.router, args.host, args.listen)
        print(f"CA, {', '.join(names)} (meshed), {clients} in {out}")
        return 0
    make_leaf(out, "router", ["localhost", "127.0.0.1", *args.host])
    listen = args.listen or ["tls/0.0.0.0:7447"]
    connect = args.connect or [f"tls/{(args.host or ['127.0.0.1'])[0]}:7447"]
    write_json(out / "router.json5", router_config(out, campuses, listen))
    write_clients(out, campuses, connect)
    print(f"CA, router, {clients} in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
