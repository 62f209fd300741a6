"""The cell's Zenoh security configuration, written once: identities, passwords, TLS and access control.

Every node (router, each service, each monitor) gets a json5 file built here. The same builder writes
the shipped files under deploy/zenoh/ (paths as mounted in the containers, /etc/hrc/...) and the
per-run files of ``hrc up`` (paths inside the run directory), so the embedded cell enforces exactly the
access control a production cell does. ``python -m hrc.zenohcfg --out DIR`` regenerates them; a test
checks that the shipped files are this module's output.

Security model (docs/DEPLOY.md): every link is mutual TLS. The side that accepts a link knows the
other side by its client certificate (CN X, clientAuth only) *and* its user name and password (usrpwd,
checked against its dictionary); the side that opened it knows the other side only by its server
certificate (CN X.server, serverAuth only), since usrpwd is one-way. Each node's access-control list
gives the rights of identity X to exactly these two subjects: "CN X and user X" (both on one link) and
"CN X.server" (only the listening identities: the router and the services). TLS refuses a server
certificate offered as a client one and the reverse, so neither a password nor the wrong half of a
key pair stands in for the other. Everything else is denied; only ``safety_walls`` may put on
``safety/approved``.
"""

from __future__ import annotations

import argparse
import json
import secrets
import subprocess
import sys
from importlib import resources
from pathlib import Path

from common.messages import SERVICES, Keys

CERT_SCRIPT_DATA = "data/make-dev-certs.sh"
"""The development-certificate script, shipped inside the hrc package (package data, so that an
installed wheel has it; deploy/make-dev-certs.sh in the source tree is a link to it)."""
CERT_SCRIPT = Path(str(resources.files("hrc").joinpath(CERT_SCRIPT_DATA)))
DEFAULT_OUT = Path("deploy") / "zenoh"  # the shipped files, from the repository root

ROUTER = "router"
MONITOR = "monitor"  # read-only observers: hrc monitor, hrc up's own view, health checks
OPERATOR = "operator"  # a person's tool: may also ask for a sensor tare or a supervisor reset
CLIENTS: tuple[str, ...] = (MONITOR, OPERATOR)
IDENTITIES: tuple[str, ...] = (ROUTER, *SERVICES, *CLIENTS)
"""Every identity of a cell: a client certificate (CN = the identity), a user name and password, and
for the listening ones a server certificate (CN = the identity + SERVER_SUFFIX)."""
LISTENERS: tuple[str, ...] = (ROUTER, *SERVICES)
"""Identities that accept links: the router, and the services (peers link to each other directly)."""
SERVER_SUFFIX = ".server"

PKI_DIR = "/etc/hrc/pki"  # where the containers mount the certificates
ZENOH_DIR = "/etc/hrc/zenoh"  # where the containers mount these configs and dictionaries
ROUTER_PORT = 7447
ROUTER_USERS = "router-users.txt"  # the router accepts every identity
CELL_USERS = "cell-users.txt"  # a service accepts only other services (monitors go through the router)

ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                "liveliness_token", "liveliness_query", "declare_liveliness_subscriber")

_K = Keys("CELL")


def rel(key: str) -> str:
    """A cell key as an ACL key expression for every cell: hrc/CELL/x -> hrc/*/x."""
    return key.replace(f"{_K.prefix}/", "hrc/*/", 1)


CELL_ALL = "hrc/**"
ADV = "@adv/**"  # zenoh-ext's history caches and publisher tokens live under <key>/@adv/...
CELL_ADV = f"{CELL_ALL}/{ADV}"  # a verbatim chunk: `**` alone never matches @adv


def adv(key: str) -> str:
    """The history-cache keys of one published key, as an ACL key expression."""
    return f"{rel(key)}/{ADV}"


HISTORY_READERS: tuple[str, ...] = ("recorder", "monitor", "operator")
"""Identities that may query the publishers' history caches (late joiners: recorder, monitors)."""
PUTS: dict[str, tuple[str, ...]] = {
    "sensor_gw": (_K.wrench,),
    "controller": (_K.command, _K.identify, _K.param_change),
    "safety_walls": (_K.approved, _K.safety_status, _K.safety_param_change),
    "robot_gw": (_K.robot_state,),
    "recorder": (),
}
"""Data keys each service alone may publish (besides its own log)."""
QUERYABLES: dict[str, tuple[str, ...]] = {
    "sensor_gw": (_K.tare,),
    "safety_walls": (_K.safety_reset, _K.safety_param_get, _K.safety_param_set),
    "controller": (_K.param_get, _K.param_set),
}
"""Queryables each service alone may declare and answer (besides its own health)."""
OPERATOR_QUERIES: tuple[str, ...] = (_K.tare, _K.safety_reset, _K.param_set, _K.safety_param_set)
"""Queries only the operator identity may ask (a live parameter change among them: hrc param set)."""
EVERYONE_QUERIES: tuple[str, ...] = (_K.health_all, _K.param_get, _K.safety_param_get)
"""Queries every identity may ask (health; the controller's and the supervisor's parameters:
hrc param list/get)."""


def dev_password(identity: str) -> str:
    """The development password of an identity (shipped in the repo: never use on a real cell)."""
    return f"dev-{identity}-not-secret"


def acl_block() -> dict:
    """The cell's access-control list, the same on every node (default deny, ingress by identity)."""
    rules: list[dict] = [
        {"id": "egress", "messages": list(ALL_MESSAGES), "flows": ["egress"], "permission": "allow",
         "key_exprs": [CELL_ALL, CELL_ADV]},
        {"id": "observe", "flows": ["ingress"], "permission": "allow",
         "messages": ["declare_subscriber", "declare_liveliness_subscriber", "liveliness_query"],
         "key_exprs": [CELL_ALL, CELL_ADV]},
        {"id": "ask_history", "messages": ["query"], "flows": ["ingress"], "permission": "allow",
         "key_exprs": [CELL_ADV]},
        {"id": "ask_health", "messages": ["query"], "flows": ["ingress"], "permission": "allow",
         "key_exprs": [rel(k) for k in EVERYONE_QUERIES]},
        {"id": "forward", "messages": list(ALL_MESSAGES), "flows": ["ingress"], "permission": "allow",
         "key_exprs": [CELL_ALL, CELL_ADV]},
        {"id": "operate", "messages": ["query"], "flows": ["ingress"], "permission": "allow",
         "key_exprs": [rel(k) for k in OPERATOR_QUERIES]},
    ]
    for s in SERVICES:
        rules.append({"id": f"publish_{s}", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
                      "key_exprs": [rel(k) for k in (*PUTS[s], _K.log(s))]})
        own = (*PUTS[s], _K.log(s))  # each with a history cache: its token, queryable and replies
        rules.append({"id": f"presence_{s}", "messages": ["liveliness_token"], "flows": ["ingress"],
                      "permission": "allow", "key_exprs": [rel(_K.alive(s)), *(adv(k) for k in own)]})
        rules.append({"id": f"answer_{s}", "messages": ["declare_queryable", "reply"], "flows": ["ingress"],
                      "permission": "allow",
                      "key_exprs": [rel(k) for k in (*QUERYABLES.get(s, ()), _K.health(s))]
                      + [adv(k) for k in own]})
        # a history reply carries the cached sample's own key, not the cache's
        rules.append({"id": f"replay_{s}", "messages": ["reply"], "flows": ["ingress"], "permission": "allow",
                      "key_exprs": [rel(k) for k in own]})
    subjects = []
    both: dict[str, list[str]] = {}
    for ident in IDENTITIES:
        # links it opened to us: its client certificate and its user name, on the same link
        subjects.append({"id": ident, "cert_common_names": [ident], "usernames": [ident]})
        both[ident] = [ident]
        if ident in LISTENERS:  # links we opened to it: its server certificate (no usrpwd that way)
            subjects.append({"id": f"{ident}@listener", "cert_common_names": [server_cn(ident)]})
            both[ident].append(f"{ident}@listener")
    everyone = [s for i in IDENTITIES for s in both[i]]
    policies = [
        {"id": "everyone_reads", "rules": ["egress", "observe", "ask_health"], "subjects": everyone},
        {"id": "router_forwards", "rules": ["forward"], "subjects": both[ROUTER]},
        {"id": "operator_operates", "rules": ["operate"], "subjects": both[OPERATOR]},
        {"id": "late_joiners_ask_history", "rules": ["ask_history"],
         "subjects": [x for i in HISTORY_READERS for x in both[i]]},
    ]
    for s in SERVICES:
        policies.append({"id": f"{s}_publishes",
                         "rules": [f"publish_{s}", f"presence_{s}", f"answer_{s}", f"replay_{s}"],
                         "subjects": both[s]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


def server_cn(identity: str) -> str:
    """The common name of an identity's server certificate (the one it shows when accepting links)."""
    return identity + SERVER_SUFFIX


def tls_block(identity: str, pki_dir: str, listens: bool) -> dict:
    """TLS settings: our CA only; the client certificate to open links, the server one to accept them;
    mutual TLS on every listener."""
    block = {
        "root_ca_certificate": f"{pki_dir}/ca.pem",
        "connect_certificate": f"{pki_dir}/{identity}.pem",
        "connect_private_key": f"{pki_dir}/{identity}.key",
        # Identity is the CN, checked by the ACL; endpoints are IP addresses learnt by gossip, which a
        # certificate cannot list in advance. The CA is the cell's own and issues only cell identities.
        "verify_name_on_connect": False,
        # mutual TLS: a listener accepts only certificates of the cell's CA, an opener shows its own
        "enable_mtls": True,
    }
    if listens:
        server = server_cn(identity)
        block.update({"listen_certificate": f"{pki_dir}/{server}.pem",
                      "listen_private_key": f"{pki_dir}/{server}.key"})
    return block


def node_config(identity: str, pki_dir: str = PKI_DIR, zenoh_dir: str = ZENOH_DIR,
                password: str | None = None, router_host: str = "127.0.0.1") -> dict:
    """The json5 content (as a dict) for one node of the cell."""
    if identity not in IDENTITIES:
        raise ValueError(f"unknown identity {identity!r}; one of {', '.join(IDENTITIES)}")
    pw = password if password is not None else dev_password(identity)
    router_ep = f"tls/{router_host}:{ROUTER_PORT}"
    conf: dict = {"scouting": {"multicast": {"enabled": False}}}
    usrpwd: dict = {"user": identity, "password": pw}
    if identity == ROUTER:
        conf["mode"] = "router"
        conf["listen"] = {"endpoints": [f"tls/0.0.0.0:{ROUTER_PORT}"]}
        del usrpwd["user"], usrpwd["password"]  # a router only accepts links
        usrpwd["dictionary_file"] = f"{zenoh_dir}/{ROUTER_USERS}"
    elif identity in SERVICES:
        conf["mode"] = "peer"
        conf["connect"] = {"endpoints": [router_ep]}
        # of two peers that learn of each other, only one opens the link: two opening at once (a TLS
        # handshake each) can both fail, and the pair is then left without a direct link
        conf["scouting"]["gossip"] = {"autoconnect_strategy": {"peer": {"to_router": "always",
                                                                         "to_peer": "greater-zid"}}}
        # peers link to each other directly (gossip); compose sets a reachable address per host
        conf["listen"] = {"endpoints": ["tls/127.0.0.1:0"]}
        usrpwd["dictionary_file"] = f"{zenoh_dir}/{CELL_USERS}"
    else:
        conf["mode"] = "client"
        conf["connect"] = {"endpoints": [router_ep]}
    listens = identity in LISTENERS
    conf["transport"] = {
        "link": {"protocols": ["tls"], "tls": tls_block(identity, pki_dir, listens)},
        "auth": {"usrpwd": usrpwd},
    }
    if listens:  # clients accept no links; the router and every service police what they receive
        conf["access_control"] = acl_block()
    return conf


def dictionary(identities: tuple[str, ...], passwords: dict[str, str]) -> str:
    """A usrpwd dictionary file: one ``user:password`` per line."""
    return "".join(f"{i}:{passwords[i]}\n" for i in identities)


HEADER = ("// Generated by `python -m hrc.zenohcfg` from hrc/zenohcfg.py: edit that, not this file.\n"
          "// {what}\n")


def write_all(out: Path, pki_dir: str = PKI_DIR, zenoh_dir: str = ZENOH_DIR,
              passwords: dict[str, str] | None = None, router_host: str = "127.0.0.1") -> dict[str, Path]:
    """Write one json5 per identity and the two dictionaries into ``out``; returns identity -> path."""
    out.mkdir(parents=True, exist_ok=True)
    pw = passwords or {i: dev_password(i) for i in IDENTITIES}
    what = ("DEVELOPMENT passwords (public in the repository): generate your own with "
            "`python -m hrc.zenohcfg --out DIR --random-passwords`." if passwords is None
            else "Passwords generated for this installation: keep this directory private.")
    paths = {}
    for ident in IDENTITIES:
        p = out / f"{ident}.json5"
        body = json.dumps(node_config(ident, pki_dir, zenoh_dir, pw[ident], router_host), indent=2)
        p.write_text(HEADER.format(what=what) + body + "\n")
        paths[ident] = p
    (out / ROUTER_USERS).write_text(dictionary(IDENTITIES[1:], pw))
    (out / CELL_USERS).write_text(dictionary(SERVICES, pw))
    if passwords is not None:
        for f in (out / ROUTER_USERS, out / CELL_USERS, *paths.values()):
            f.chmod(0o600)
    return paths


def make_dev_pki(out: Path) -> None:
    """A development CA and one certificate per identity in ``out`` (hrc/data/make-dev-certs.sh)."""
    if not CERT_SCRIPT.is_file():
        raise RuntimeError(f"{CERT_SCRIPT} is missing: cannot make the development certificates")
    res = subprocess.run(["bash", str(CERT_SCRIPT), str(out), *IDENTITIES], capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"make-dev-certs.sh failed: {res.stderr.strip() or res.stdout.strip()}")


def prepare_run(run_dir: Path) -> dict[str, Path]:
    """Development certificates and every node's config for one ``hrc up`` run (inside ``run_dir``)."""
    pki = run_dir / "pki"
    make_dev_pki(pki)
    zdir = run_dir / "zenoh"
    return write_all(zdir, str(pki), str(zdir))


def main(argv: list[str] | None = None) -> int:
    """Regenerate the cell's Zenoh configs (./deploy/zenoh/ by default)."""
    p = argparse.ArgumentParser(prog="python -m hrc.zenohcfg", description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(DEFAULT_OUT),
                   help=f"output directory (default: {DEFAULT_OUT}, relative to the current directory: "
                        "run it from the repository root to regenerate the shipped files)")
    p.add_argument("--pki-dir", default=PKI_DIR, help="where the nodes find the certificates")
    p.add_argument("--zenoh-dir", default=ZENOH_DIR, help="where the nodes find the dictionaries")
    p.add_argument("--router-host", default="127.0.0.1", help="the router's address as the nodes see it")
    p.add_argument("--random-passwords", action="store_true",
                   help="a fresh random password per identity instead of the development ones")
    args = p.parse_args(argv)
    pw = {i: secrets.token_urlsafe(24) for i in IDENTITIES} if args.random_passwords else None
    paths = write_all(Path(args.out), args.pki_dir, args.zenoh_dir, pw, args.router_host)
    print(f"hrc zenohcfg: {len(paths)} configs and 2 dictionaries in {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
