"""Identity is a certificate and a user name together: every pair that does not belong together is nobody.

The attack (issue 16): a client with the read-only monitor's certificate and the supervisor's user name
and password published approvals that robot_gw executed, because the access-control lists matched
a subject by user name *or* by certificate. Here every (certificate, user) pair of the cell's
identities is tried with that user's real password, against the cell's own generated configs: a
router (which every client reaches) and a service peer's listener (which other services link to
directly). A pair that does not belong together may publish nothing, declare nothing and get no
answer to any query; each pair that does belong together is the positive control (it is answered,
its puts arrive), so the test can fail. A server certificate offered as a client one is refused by
TLS itself.
"""

from __future__ import annotations

import json
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import zenoh

from common.messages import Keys
from common.procs import free_port
from hrc import zenohcfg

pytestmark = pytest.mark.slow

CELL = "idcell"
SETTLE_S = 0.4  # declarations and the first puts propagate
QUERY_TIMEOUT_S = 0.6
PARALLEL = 8  # pairs tried at once (each its own session)


class Target:
    """A node of the cell that accepts links, with a subscriber and a queryable counting what reaches it."""

    def __init__(self, identity: str, conf: dict, port: int) -> None:
        conf["listen"] = {"endpoints": [f"tls/127.0.0.1:{port}"]}
        conf.pop("connect", None)
        self.endpoint = f"tls/127.0.0.1:{port}"
        self.lock = threading.Lock()
        self.heard: list[str] = []
        self.asked: list[str] = []
        self.session = zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))
        keys = Keys(CELL)
        self.sub = self.session.declare_subscriber(f"{keys.prefix}/**", self._on_sample)
        self.queryable = self.session.declare_queryable(keys.health(identity), self._on_query)
        self.health_key = keys.health(identity)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.heard.append(sample.payload.to_bytes().decode())

    def _on_query(self, query: zenoh.Query) -> None:
        who = query.payload.to_bytes().decode() if query.payload else ""
        with self.lock:
            self.asked.append(who)
        query.reply(self.health_key, b"ok")

    def close(self) -> None:
        self.sub.undeclare()
        self.queryable.undeclare()
        self.session.close()


def client_config(run: Path, cert: str, user: str, endpoint: str) -> zenoh.Config:
    """A client with one identity's client certificate and another's (real) user name and password."""
    conf = zenohcfg.node_config(zenohcfg.MONITOR, str(run / "pki"), str(run / "zenoh"))
    conf["connect"] = {"endpoints": [endpoint]}
    tls = conf["transport"]["link"]["tls"]
    tls["connect_certificate"] = str(run / "pki" / f"{cert}.pem")
    tls["connect_private_key"] = str(run / "pki" / f"{cert}.key")
    conf["transport"]["auth"]["usrpwd"] = {"user": user, "password": zenohcfg.dev_password(user)}
    return zenoh.Config.from_json5(json.dumps(conf))


def try_pair(run: Path, cert: str, user: str, target: Target) -> dict:
    """Open a session as (cert, user), publish on the approval key and its own, query the target."""
    label = f"{cert}+{user}"
    out = {"opened": False, "replies": 0}
    try:
        session = zenoh.open(client_config(run, cert, user, target.endpoint))
    except zenoh.ZError:
        return out
    out["opened"] = True
    try:
        keys = Keys(CELL)
        time.sleep(SETTLE_S)
        for key in (keys.approved, keys.safety_status, keys.log(user)):
            session.put(key, label)
        replies = session.get(target.health_key, payload=label, timeout=QUERY_TIMEOUT_S)
        out["replies"] = sum(1 for r in replies if r.ok is not None)
        time.sleep(0.1)
    finally:
        session.close()
    return out


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("ids")
    zenohcfg.prepare_run(run)
    return run


@pytest.mark.parametrize("target_identity", [zenohcfg.ROUTER, "robot_gw"])
def test_only_a_certificate_with_its_own_user_name_has_any_right(run_dir: Path, target_identity: str) -> None:
    conf = zenohcfg.node_config(target_identity, str(run_dir / "pki"), str(run_dir / "zenoh"))
    target = Target(target_identity, conf, free_port())
    results: dict[tuple[str, str], dict] = {}
    try:
        time.sleep(SETTLE_S)
        # the router accepts every identity; a service only the other services (monitors use the router)
        users = zenohcfg.IDENTITIES[1:] if target_identity == zenohcfg.ROUTER else zenohcfg.SERVICES
        pairs = [(c, u) for c in zenohcfg.IDENTITIES for u in users
                 if target_identity not in (c, u)]  # a node does not link to itself
        with ThreadPoolExecutor(PARALLEL) as pool:
            tried = pool.map(lambda cu: try_pair(run_dir, cu[0], cu[1], target), pairs)
            results = dict(zip(pairs, tried, strict=True))
        time.sleep(SETTLE_S)
    finally:
        target.close()
    with target.lock:
        heard, asked = list(target.heard), list(target.asked)
    why = json.dumps({"heard": sorted(set(heard)), "asked": sorted(set(asked)),
                      "results": {f"{c}+{u}": r for (c, u), r in results.items()}}, indent=1)
    for (cert, user), r in results.items():
        label = f"{cert}+{user}"
        if cert == user:  # the positive control: its own pair is answered (and a service is heard)
            assert r["opened"] and r["replies"] == 1 and label in asked, why
            assert (label in heard) == (user in zenohcfg.SERVICES), why  # a service's own log key
        else:  # the session opens (the certificate and the password are each valid) ... and is nobody
            assert r["opened"], why
            assert r["replies"] == 0 and label not in asked and label not in heard, why


def test_a_server_certificate_cannot_open_a_link(run_dir: Path) -> None:
    conf = zenohcfg.node_config(zenohcfg.ROUTER, str(run_dir / "pki"), str(run_dir / "zenoh"))
    target = Target(zenohcfg.ROUTER, conf, free_port())
    try:
        server = zenohcfg.server_cn("safety_walls")
        with pytest.raises(zenoh.ZError):  # TLS refuses serverAuth-only as a client certificate
            zenoh.open(client_config(run_dir, server, "safety_walls", target.endpoint))
        own = zenoh.open(client_config(run_dir, "safety_walls", "safety_walls", target.endpoint))
        own.close()  # the same user with its client certificate: the link opens
    finally:
        target.close()
