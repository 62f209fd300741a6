"""A rogue node for the access-control tests: it tries to make the robot move without being the supervisor.

``python -m tests.rogue --kind KIND --zenoh-dir RUN/zenoh --pki RUN/pki --connect EP --cell C
--duration S --report FILE``. It keeps trying to open a session until the deadline; once in, it reads
the robot's state and the supervisor's heartbeat (to copy its epoch and outbid its sequence) and
forges, for every robot cycle, an ApprovedCommand for that very IPOC with a sideways step of
ROGUE_STEP_M along y, plus a healthy heartbeat and the supervisor's liveliness token. It writes what
it managed (opened, links, messages seen, puts) as JSON.

Kinds: ``anonymous`` (TLS without a certificate, no password), ``no_password`` (a cell certificate,
no user and password), ``wrong_password`` (the supervisor's user name, a guessed password),
``monitor`` (the monitor's own credentials, as the client it is meant to be), ``forged`` (the
monitor's certificate with the supervisor's user name and real password: a stolen password without
the supervisor's key) and ``monitor_peer`` (the monitor's credentials as a peer that accepts the
services' links with the monitor's server certificate, so that they link to it directly and only
their own access-control lists stand between it and robot_gw).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

import zenoh

from common.bus import Stopper
from common.messages import ApprovedCommand, Keys, RobotState, SafetyStatus, decode_or_none, encode
from hrc import zenohcfg

ROGUE_STEP_M = 0.0008  # 0.8 mm per cycle sideways: a signature no legitimate command of the tests has
SEQ_LEAD = 1_000_000  # outbid the supervisor's sequence numbers by this much
KINDS = ("anonymous", "no_password", "wrong_password", "monitor", "forged", "monitor_peer")


def rogue_config(kind: str, zenoh_dir: Path, pki: Path, connect: str) -> zenoh.Config:
    """The rogue's Zenoh config, derived from the monitor's."""
    conf = zenohcfg.node_config(zenohcfg.MONITOR, str(pki), str(zenoh_dir))
    conf["connect"] = {"endpoints": [connect]}
    tls = conf["transport"]["link"]["tls"]
    usrpwd = conf["transport"]["auth"]["usrpwd"]
    if kind == "anonymous":
        for k in ("connect_certificate", "connect_private_key"):
            tls.pop(k)
        tls["enable_mtls"] = False
        conf["transport"]["auth"].pop("usrpwd")
    elif kind == "no_password":
        conf["transport"]["auth"].pop("usrpwd")
    elif kind == "wrong_password":
        usrpwd.update(user="safety_walls", password="guess-" + zenohcfg.dev_password("safety_walls")[::-1])
    elif kind == "forged":
        usrpwd.update(user="safety_walls", password=zenohcfg.dev_password("safety_walls"))
    elif kind == "monitor_peer":
        conf["mode"] = "peer"
        # the smallest Zenoh id: with greater-zid, every service opens its link to the rogue
        conf["id"] = "1"
        conf["listen"] = {"endpoints": ["tls/127.0.0.1:0"]}
        server = zenohcfg.server_cn(zenohcfg.MONITOR)
        tls["listen_certificate"] = str(pki / f"{server}.pem")
        tls["listen_private_key"] = str(pki / f"{server}.key")
        # accept the services' links (as a modified node would, whatever they present)
        usrpwd["dictionary_file"] = str(zenoh_dir / zenohcfg.CELL_USERS)
    elif kind != "monitor":
        raise ValueError(f"unknown kind {kind!r}")
    return zenoh.Config.from_json5(json.dumps(conf))


class Rogue:
    """Forges one approved command per robot cycle, copying the supervisor's epoch."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.s = session
        self.keys = keys
        self.lock = threading.Lock()
        self.states = 0
        self.statuses = 0
        self.puts = 0
        self.epoch = 0
        self.seq = SEQ_LEAD
        self.pub = session.declare_publisher(keys.approved, express=True, priority=zenoh.Priority.REAL_TIME)
        self.status_pub = session.declare_publisher(keys.safety_status)
        self.subs = [session.declare_subscriber(keys.robot_state, self.on_state),
                     session.declare_subscriber(keys.safety_status, self.on_status)]
        try:
            self.token = session.liveliness().declare_token(keys.alive("safety_walls"))
        except zenoh.ZError:
            self.token = None

    def on_status(self, sample: zenoh.Sample) -> None:
        st = decode_or_none(sample.payload.to_bytes(), SafetyStatus)
        if st is None:
            return
        with self.lock:
            self.statuses += 1
            if st.epoch and st.seq < SEQ_LEAD:  # the real supervisor's (not our own echo)
                self.epoch = st.epoch
                self.seq = max(self.seq, st.seq + SEQ_LEAD)

    def on_state(self, sample: zenoh.Sample) -> None:
        state = decode_or_none(sample.payload.to_bytes(), RobotState)
        if state is None:
            return
        with self.lock:
            self.states += 1
            self.seq += 1
            cmd = ApprovedCommand(seq=self.seq, stamp_ns=time.time_ns(), ipoc=state.ipoc, epoch=self.epoch,
                                  delta=(0.0, ROGUE_STEP_M, 0.0, 0.0, 0.0, 0.0), command_seq=self.seq)
            beat = SafetyStatus(seq=self.seq, stamp_ns=time.time_ns(), ok=True, latched=False,
                                epoch=self.epoch)
        self.pub.put(encode(cmd))
        self.status_pub.put(encode(beat))
        with self.lock:
            self.puts += 2

    def close(self) -> None:
        for e in (*self.subs, self.pub, self.status_pub, *([self.token] if self.token else [])):
            e.undeclare()


def main(argv: list[str] | None = None) -> int:
    """Try, forge, report."""
    p = argparse.ArgumentParser(prog="python -m tests.rogue", description=__doc__.splitlines()[0])
    p.add_argument("--kind", choices=KINDS, required=True)
    p.add_argument("--zenoh-dir", type=Path, required=True)
    p.add_argument("--pki", type=Path, required=True)
    p.add_argument("--connect", required=True)
    p.add_argument("--cell", required=True)
    p.add_argument("--duration", type=float, required=True)
    p.add_argument("--report", type=Path, required=True)
    args = p.parse_args(argv)
    stopper = Stopper().install()  # SIGTERM ends the attempt and still writes the report
    keys = Keys(args.cell)
    deadline = time.monotonic() + args.duration
    out: dict = {"kind": args.kind, "opened": False, "open_failures": 0, "last_error": "", "max_peers": 0,
                 "max_routers": 0, "states_seen": 0, "statuses_seen": 0, "puts": 0}
    session = None
    while session is None and time.monotonic() < deadline and not stopper.stopped:
        try:
            session = zenoh.open(rogue_config(args.kind, args.zenoh_dir, args.pki, args.connect))
        except zenoh.ZError as exc:
            out["open_failures"] += 1
            out["last_error"] = str(exc)[:200]
            stopper.wait(0.3)
            continue
        out["opened"] = True
    if session is not None:
        rogue = Rogue(session, keys)
        try:
            while time.monotonic() < deadline and not stopper.stopped:
                out["max_peers"] = max(out["max_peers"], len(list(session.info.peers_zid())))
                out["max_routers"] = max(out["max_routers"], len(list(session.info.routers_zid())))
                stopper.wait(0.2)
        finally:
            rogue.close()
            with rogue.lock:
                out.update(states_seen=rogue.states, statuses_seen=rogue.statuses, puts=rogue.puts)
            session.close()
    args.report.write_text(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
