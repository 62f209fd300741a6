"""robot_gw: answers every KUKA RSI packet in time, with the supervisor's approved correction or a brake.

The wiring only: the command line (``cli``), then ``main``: the RSI socket, the runner's session
and policy (SCHED_FIFO, gc frozen and disabled), :class:`services.robot_gw.shell.RobotGateway` on
them and its loop until SIGTERM/SIGINT. See services/robot_gw/README.md and docs/RSI.md.
"""

from __future__ import annotations

import argparse
import contextlib
import sys

import msgspec
import zenoh

from common import bus, runner
from common.runner import EXIT_OK, Launch, Policy, Refusal, Service
from services.robot_gw.config import RobotGwConfig
from services.robot_gw.shell import RobotGateway, loop, make_encoder, open_socket, split_host_port

SERVICE = "robot_gw"
PROG = "hrc-robot-gw"
SUPERVISOR = "safety_walls"


def main(conf: Launch[RobotGwConfig]) -> int:
    """Answer the robot until SIGTERM/SIGINT; returns the exit code."""
    cfg = conf.config
    try:
        encoder = make_encoder(cfg)
    except (OSError, ValueError) as exc:
        return runner.refuse(PROG, Refusal(f"unusable RSI settings: {exc}"))
    svc = Service(SERVICE, conf, Policy.cycle(cfg.realtime, cfg.rt_priority, gc="manual", cpu=cfg.cpu))
    try:
        sock = open_socket(cfg.rsi_bind)
    except (OSError, ValueError) as exc:
        return runner.refuse(PROG, Refusal(f"cannot bind RSI socket {cfg.rsi_bind}: {exc}"))
    keys = conf.keys
    with contextlib.closing(sock), svc:
        pub = svc.publisher(  # late joiners get the last seconds
            keys.robot_state, rate_hz=bus.CYCLE_RATE_MAX_HZ, express=True,
            priority=zenoh.Priority.REAL_TIME, congestion_control=zenoh.CongestionControl.DROP)
        gw = RobotGateway(cfg, encoder, sock, pub.put, svc.health, svc.log)
        # A health query copies the counters (cheap); percentiles are refreshed by the cycle thread.
        svc.health.extra = lambda h: gw.refresh_health(h, percentiles=False)
        svc.subscriber(keys.approved, gw.on_approved)  # inline: the callbacks only store
        svc.subscriber(keys.safety_status, gw.on_status)
        svc.liveliness_subscriber(keys.alive(SUPERVISOR), gw.on_liveliness)
        svc.announce()
        rt = svc.enter_cycle()
        host, port = sock.getsockname()
        svc.log("info", "ready", rsi_bind=f"{host}:{port}", sen_type=encoder.sen_type,
                correction_tag=encoder.correction_tag,
                cycle_s=cfg.cell.cycle.cycle_s, ipoc_per_cycle=cfg.cell.cycle.ipoc_per_cycle,
                wait_budget=cfg.wait_budget,
                max_age_cycles=cfg.max_age_cycles,
                max_step_mm=cfg.max_step_mm, max_step_deg=cfg.max_step_deg, scheduling=rt)
        loop(gw, sock, svc.stopper, svc.keep_realtime)
        gw.refresh_health()
        svc.log("info", "stopped", **dict(svc.health.counters), latency_ms=svc.health.latency_ms)
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    """Command-line options (docs/ARCHITECTURE.md, the command line every service takes)."""
    p = runner.parser(PROG, __doc__)
    p.add_argument("--rsi-bind", metavar="HOST:PORT",
                   help="UDP address the robot sends to (default: the config's rsi_bind, 127.0.0.1:49152)")
    p.add_argument("--rsi-config", metavar="FILE",
                   help="the robot's RSI_EthernetConfig.xml: Sen Type, correction tag and extras from it")
    p.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=None,
                   help="ask for SCHED_FIFO for the cycle thread (default: the config's realtime)")
    return p


def cli(argv: list[str] | None = None) -> int:
    """Entry point of hrc-robot-gw: parse, load, refuse or run."""
    args = build_parser().parse_args(argv)
    try:
        conf = runner.launch(args, RobotGwConfig)
        cfg = conf.config
        if args.rsi_bind:
            try:
                split_host_port(args.rsi_bind)
            except ValueError as exc:
                raise Refusal(f"--rsi-bind: {exc}") from None
        overrides = {k: v for k, v in (("rsi_bind", args.rsi_bind), ("rsi_config", args.rsi_config),
                                       ("realtime", args.realtime)) if v is not None and v != ""}
    except Refusal as exc:
        return runner.refuse(PROG, exc)
    return main(conf.with_config(msgspec.structs.replace(cfg, **overrides)))


if __name__ == "__main__":
    sys.exit(cli())
