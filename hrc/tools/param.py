"""``hrc param list|get|set [--run DIR] SERVICE [NAME [VALUE]]``: live parameters of a running cell.

Like ``ros2 param``: ``hrc param set --run out/run-1 controller translation.b_d 160``. Two services
have them:

- ``controller``: the law parameters. The controller validates the value as its YAML is validated
  (services/controller/params.py) and blends to it over 0.5 s without a bump; ``--persist`` also
  writes the value into the controller's YAML, so that it survives a restart.
- ``safety_walls``: the speed limits and the walls (``limits.speed``, ``walls.x.hi``, ...;
  services/safety_walls/params.py), validated as the cell spec is, and accepted only with the robot
  at rest (robot states fresh and still for 0.5 s: no recent state is not rest) and its current
  pose inside the new inner walls. Not persisted: the walls are the cell spec's, shared by every
  service; edit cell.yaml for the next start.

Every change goes out on ``<service>/param/change`` (recorded, shown by hrc monitor and the Foxglove
view, listed by hrc up as ``parameter_changes``). Only the operator identity may set (the cell's
ACL, hrc/zenohcfg.py).

Exit codes: 0 done; 2 refused (not a parameter, a value out of its bounds: the field's reason; for
the supervisor also: the robot moving or not known to be at rest, or the new walls would leave it
outside; a service without live parameters); 3 no answer (the cell not reachable, or this identity
not allowed to ask: only the operator may set).
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from pathlib import Path

import msgspec
import yaml
import zenoh

from common.bus import zenoh_config
from common.cell import load_service
from common.config import ConfigError, read_mapping
from common.messages import DEFAULT_CELL, Keys, ParamChange, decode_or_none
from hrc import findcell, zenohcfg

EXIT_OK, EXIT_REFUSED, EXIT_NO_ANSWER = 0, 2, 3
QUERY_TIMEOUT_S = 5.0
SERVICES_WITH_PARAMS = ("controller", "safety_walls")


def service_keys(keys: Keys, service: str) -> tuple[str, str]:
    """(get, set) key expressions of one service's live parameters."""
    if service == "safety_walls":
        return keys.safety_param_get, keys.safety_param_set
    return keys.param_get, keys.param_set


class ChangeWatch:
    """hrc up's list of the parameter changes the controller and the supervisor accepted during the run."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.lock = threading.Lock()
        self.changes: list[dict] = []
        self.sub: zenoh.Subscriber | None = session.declare_subscriber(keys.param_change_all, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        change = decode_or_none(sample.payload.to_bytes(), ParamChange)
        if change is None:
            return
        with self.lock:
            self.changes.append(msgspec.to_builtins(change))

    def close(self) -> None:
        """Undeclare (before the session closes); the list stays. Twice is once."""
        if self.sub is not None:
            self.sub.undeclare()
            self.sub = None


def persist(config: Path, name: str, value: float) -> None:
    """Write ``model.<name>`` into the controller's YAML, checked by loading it as the controller does."""
    data = read_mapping(config)
    model = data.setdefault("model", {})
    head, _, field = name.partition(".")
    if field:
        model.setdefault(head, {})[field] = value
    else:
        model[head] = value
    tmp = config.with_name(config.name + ".tmp")
    tmp.write_text(yaml.safe_dump(data, sort_keys=False))
    from services.controller.config import ControllerConfig

    try:
        load_service(tmp, ControllerConfig)
    except ConfigError:
        tmp.unlink()
        raise
    tmp.replace(config)


def _session(args: argparse.Namespace, identity: str) -> tuple[zenoh.Session, Keys] | str:
    cell, connect, zfile = args.cell, list(args.connect), args.zenoh
    if args.run:
        run = Path(args.run)
        info = findcell.read_run(run)  # the run.json hrc up writes at start, as every tool reads it
        if info is None:
            return f"--run {run}: no {findcell.RUN_FILE} of an hrc up there"
        cell = info["cell"]
        connect = connect or [info["endpoint"]]
        zfile = zfile or str(run / "zenoh" / f"{identity}.json5")
    try:
        conf = zenoh_config(zfile, connect, [], "client" if connect else None)
        conf.insert_json5("connect/timeout_ms", "3000")
        return zenoh.open(conf), Keys(cell)
    except (zenoh.ZError, OSError, ValueError) as exc:
        return f"cannot open a session: {exc}"


def _ask(session: zenoh.Session, key: str, payload: bytes) -> dict | None:
    for reply in session.get(key, payload=payload, timeout=QUERY_TIMEOUT_S):
        if reply.ok is not None:
            try:
                return json.loads(reply.ok.payload.to_bytes())
            except ValueError:
                return None
    return None


def run(args: argparse.Namespace) -> int:
    """One list, get or set; see the module's docstring for the exit codes."""
    if args.service not in SERVICES_WITH_PARAMS:
        print(f"hrc param: {args.service} has no live parameters (only: {', '.join(SERVICES_WITH_PARAMS)})",
              file=sys.stderr)
        return EXIT_REFUSED
    if args.verb in ("get", "set") and not args.name:
        print(f"hrc param {args.verb}: give NAME", file=sys.stderr)
        return EXIT_REFUSED
    if args.verb == "set" and args.value is None:
        print("hrc param set: give NAME VALUE", file=sys.stderr)
        return EXIT_REFUSED
    if args.persist and args.service != "controller":
        print(f"hrc param: --persist writes only the controller's YAML; the {args.service}'s limits and "
              "walls are the cell spec's (cell.yaml, shared by every service): edit it for the next start",
              file=sys.stderr)
        return EXIT_REFUSED
    identity = args.identity or (zenohcfg.OPERATOR if args.verb == "set" else zenohcfg.MONITOR)
    opened = _session(args, identity)
    if isinstance(opened, str):
        print(f"hrc param: {opened}", file=sys.stderr)
        return EXIT_NO_ANSWER
    session, keys = opened
    get_key, set_key = service_keys(keys, args.service)
    try:
        if args.verb == "set":
            req = msgspec.json.encode({"name": args.name, "value": args.value, "by": identity})
            answer = _ask(session, set_key, req)
        else:
            answer = _ask(session, get_key, b"{}")
    finally:
        session.close()
    if answer is None:
        print(f"hrc param: no answer from the {args.service} within {QUERY_TIMEOUT_S:g} s (not running, or "
              f"the identity {identity!r} may not ask this: only {zenohcfg.OPERATOR!r} may set)",
              file=sys.stderr)
        return EXIT_NO_ANSWER
    try:  # the service's answer is read as any input from the network: a malformed one is no answer
        return _show(args, answer)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        print(f"hrc param: a malformed answer from the {args.service}: {exc!r}", file=sys.stderr)
        return EXIT_NO_ANSWER


def _show(args: argparse.Namespace, answer: dict) -> int:
    """Print one answer (and persist a controller change if asked); the exit code."""
    if not answer.get("ok"):
        print(f"hrc param: refused: {answer.get('detail', '')}", file=sys.stderr)
        return EXIT_REFUSED
    if args.verb == "list":
        for name, value in answer["params"].items():
            print(f"{name} = {value:.10g}")
        return EXIT_OK
    if args.verb == "get":
        if args.name not in answer["params"]:
            print(f"hrc param: {args.name!r} is not a parameter of the {args.service}", file=sys.stderr)
            return EXIT_REFUSED
        print(f"{answer['params'][args.name]:.10g}")
        return EXIT_OK
    change = answer["change"]
    how = f"blended over {change['blend_s']:g} s" if change.get("blend_s") else "at rest, at once"
    print(f"{change['name']}: {change['old']:.10g} -> {change['new']:.10g} ({how})")
    if args.persist:
        run_config = Path(args.run) / "controller.yaml" if args.run else None
        config = Path(args.config) if args.config else run_config
        if config is None:
            print("hrc param: --persist needs --config FILE or --run DIR", file=sys.stderr)
            return EXIT_REFUSED
        try:
            persist(config, change["name"], change["new"])
        except (ConfigError, OSError) as exc:
            print(f"hrc param: live, but not written to {config}: {exc}", file=sys.stderr)
            return EXIT_REFUSED
        print(f"written to {config}")
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``hrc param`` to the umbrella command."""
    p = sub.add_parser("param", help="list, get or set live parameters (controller; safety_walls at rest)",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("verb", choices=("list", "get", "set"))
    p.add_argument("service")
    p.add_argument("name", nargs="?")
    p.add_argument("value", nargs="?")
    p.add_argument("--run", metavar="DIR", help="an hrc up run directory: its cell, router and identities")
    p.add_argument("--connect", action="append", default=[], metavar="ENDPOINT")
    p.add_argument("--zenoh", metavar="FILE", help="Zenoh config (json5) with the identity's credentials")
    p.add_argument("--identity", choices=zenohcfg.IDENTITIES,
                   help="with --run: whose credentials (default: operator to set, monitor to read)")
    p.add_argument("--cell", default=DEFAULT_CELL)
    p.add_argument("--persist", action="store_true",
                   help="also write the value into the controller's YAML (--config FILE, or the run's)")
    p.add_argument("--config", metavar="FILE", help="the controller's YAML for --persist")
    p.set_defaults(func=run)


def main(argv: list[str] | None = None) -> int:
    """``python -m hrc.tools.param``: the same command without the umbrella's other sub-commands (faster)."""
    ap = argparse.ArgumentParser(prog="hrc")
    register(ap.add_subparsers(dest="command", required=True))
    args = ap.parse_args(["param", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
