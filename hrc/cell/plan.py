"""``hrc up``'s plan: from its arguments to the processes, configs and fault drills of one run.

Pure: nothing here starts a process or opens a session. The run loop (hrc/cell/up.py) takes a Plan and
carries it out; tests can read a Plan without running anything. The order in which services start
and stop is written here once.
"""

from __future__ import annotations

import argparse
import math
import shlex
import socket
from dataclasses import dataclass, field
from pathlib import Path

import msgspec

from common.cell import CELL_FILE, CellSpec, load_cell
from common.config import ConfigError
from common.messages import SERVICES
from common.procs import free_port, python_argv
from core.params import ModelSettings
from core.units import MM_PER_M
from hrc.argcheck import parsed_by
from hrc.cell import identify
from sim import cell as simcell
from sim import profiles

# Start order: the router and the stand-ins first (hrc up's own session needs the router), then the
# services as common.messages lists them. Stop order: the robot's gateway first (the robot times out
# and stops before anything else goes), the recorder late (it records the others stopping), then the
# stand-ins, the router last.
START_FIRST = ("router", "sim")
STOP_ORDER = ("robot_gw", "sensor_gw", "controller", "safety_walls", "recorder", "sim", "router")
SCENARIO_TAIL_S = 5.0  # the simulated run ends this long after the scenario at the latest

# The simulated cell's walls around the start pose: (half width, margin, hysteresis), m or rad.
SIM_WALL_XY = (0.30, 0.10, 0.02)
SIM_WALL_Z = (0.20, 0.08, 0.02)
SIM_WALL_ROT = (0.3, 0.1, 0.03)


@dataclass(frozen=True)
class ProcSpec:
    """One process of the run: its name, command line, and whether a crash is restarted."""

    name: str
    argv: list[str]
    restart: bool = True


@dataclass(frozen=True)
class Drills:
    """Fault drills, in seconds after RSI_ON: kill -9 of a service, or a shell command."""

    kills: list[tuple[float, str]] = field(default_factory=list)
    ats: list[tuple[float, str]] = field(default_factory=list)


@dataclass(frozen=True)
class Ports:
    """Loopback ports of the simulated hardware and the embedded router (picked by the caller)."""

    router: int
    rsi: int
    rdt: int
    http: int


@dataclass(frozen=True)
class Plan:
    """Everything one ``hrc up`` run will do, decided before anything starts."""

    run_dir: Path
    cell: str
    sim: bool  # stand-ins for robot and sensor (False: a real robot and sensor)
    endpoint: str  # the router's endpoint everyone connects to
    procs: list[ProcSpec]  # in start order
    configs: dict[str, Path]  # service -> its YAML, and "cell" -> the cell spec
    drills: Drills
    limit_s: float  # how long after RSI_ON the run lasts at most (inf: until stopped)
    spec: CellSpec = field(default_factory=CellSpec)  # the run's cell spec (its cycle paces the robot)

    @property
    def logs(self) -> Path:
        """Where every process writes its output."""
        return self.run_dir / "logs"

    @property
    def go_file(self) -> Path:
        """Touched at RSI_ON: the robot stand-in starts cycling once it exists."""
        return self.run_dir / "go"

    @property
    def report_file(self) -> Path:
        """The simulated hardware's JSON report."""
        return self.run_dir / "sim-report.json"

    @property
    def trace_file(self) -> Path:
        """The robot stand-in's per-cycle trace."""
        return self.run_dir / "robot-trace.csv"


def pick_ports() -> Ports:
    """Free loopback ports for one run."""
    return Ports(router=free_port(), rsi=free_port(socket.SOCK_DGRAM), rdt=free_port(socket.SOCK_DGRAM),
                 http=free_port())


def real_cell_refusal(args: argparse.Namespace) -> str | None:
    """Why a real-hardware run cannot start with these arguments, or None.

    The simulated cell's configs hold a simulated payload and walls around a simulated pose: on a
    real robot they would be wrong in the most dangerous way.
    """
    if (args.rsi_bind or args.sensor) and not (args.rsi_bind and args.sensor and args.config_dir
                                               and args.duration):
        return ("a real cell needs --rsi-bind, --sensor, --config-dir (your identified payload "
                "and your cell's walls) and --duration; refusing to start")
    if (args.rsi_bind or args.sensor) and getattr(args, "sensor_fault", None):
        return "--sensor-fault drills the stand-in sensor; a real cell has none: refusing to start"
    return None


def run_length_s(args: argparse.Namespace) -> float:
    """Seconds after RSI_ON the run lasts: ``--duration``, else the scenario's length (a real cell
    without --duration: inf, refused by :func:`real_cell_refusal`)."""
    if args.duration:
        return float(args.duration)
    if args.rsi_bind or args.sensor:
        return math.inf
    return profiles.duration(simcell.scenario(args.scenario))


def drill_refusal(args: argparse.Namespace) -> str | None:
    """Why a drill of these arguments would never fire (it is due at or after the run's end), or None."""
    end = run_length_s(args)
    due = [("--kill", f"{name}@{at:g}", at) for at, name in args.kill]
    due += [("--at", f"{at:g}={command}", at) for at, command in args.at]
    due += [("--sensor-fault", text, simcell.parse_sensor_fault(text).at_s)
            for text in getattr(args, "sensor_fault", ())]
    for option, text, at in due:
        if at >= end:
            source = "--duration" if args.duration else f"the {args.scenario!r} scenario's length"
            return (f"argument {option}: {text} is due {at:g} s after RSI_ON, but the run ends at "
                    f"{end:g} s ({source}); want 0 <= SECONDS < {end:g}")
    return None


def sim_config_data(run_dir: Path, model: str, cell: str = CellSpec().name) -> dict[str, dict]:
    """The simulated cell's spec (``cell``) and service configs, as plain data (name -> YAML content).

    The cycle is the spec's default (4 ms, IPO_FAST); the robot stand-in is given the same number
    (:func:`make_plan`), and each service checks it against the IPOC stream at run time.
    """
    x0, y0, z0 = (v / MM_PER_M for v in simcell.START_POSE[0:3])
    centre_abc = [math.radians(float(v)) for v in simcell.START_POSE[3:6]]
    payload = msgspec.to_builtins(simcell.SIM_PAYLOAD)

    def axis(c: float, half: float, margin: float, h: float) -> dict:
        return {"lo": c - half, "hi": c + half, "margin": margin, "h": h}

    walls = {
        "position": [axis(x0, *SIM_WALL_XY), axis(y0, *SIM_WALL_XY), axis(z0, *SIM_WALL_Z)],
        "orientation": [axis(0.0, *SIM_WALL_ROT)] * 3,
        "centre_abc": centre_abc,
    }
    spec = {"name": cell, **msgspec.to_builtins(CellSpec(name=cell)), "payload": payload, "walls": walls}
    return {
        "cell": spec,
        "controller": {"cell": CELL_FILE, "model": msgspec.to_builtins(ModelSettings(model=model))},  # type: ignore[arg-type]
        "safety_walls": {"cell": CELL_FILE},
        "robot_gw": {"cell": CELL_FILE},
        "sensor_gw": {},
        "recorder": {"output_dir": str(run_dir / "recordings"), "scene_from": CELL_FILE},
    }


def run_spec(configs: dict[str, Path]) -> CellSpec:
    """The run's cell spec (configs["cell"]), or the defaults if it cannot be read: the services
    refuse a bad spec themselves (exit 2), which ends the run with their message."""
    path = configs.get("cell")
    try:
        return load_cell(path) if path is not None else CellSpec()
    except ConfigError:
        return CellSpec()


def as_tls(endpoint: str) -> str:
    """Every link of the cell is TLS: a ``tcp/`` endpoint is taken as ``tls/`` on the same address."""
    return "tls/" + endpoint[4:] if endpoint.startswith("tcp/") else endpoint


def host_of(endpoint: str) -> str:
    """The address part of ``proto/host:port``."""
    return endpoint.split("/", 1)[-1].rsplit(":", 1)[0]


def make_plan(args: argparse.Namespace, run_dir: Path, zconf: dict[str, Path], ports: Ports,
              configs: dict[str, Path]) -> Plan:
    """The run's processes, in start order, with their command lines."""
    sim = not (args.rsi_bind or args.sensor)
    spec = run_spec(configs)
    endpoint = as_tls(args.router or f"tls/127.0.0.1:{ports.router}")
    common = ["--cell", args.cell, "--connect", endpoint, "--mode", args.zenoh_mode]
    router_listen = [as_tls(e) for e in args.router_listen]
    # peers listen where the router does, so that other "hosts" can link to them directly
    peer_listen = ["tls/127.0.0.1:0", *(f"tls/{host_of(e)}:0" for e in router_listen)]
    procs: list[ProcSpec] = []
    if not args.router:
        from hrc import zenohcfg

        extra = [a for e in router_listen for a in ("--listen", e)]
        procs.append(ProcSpec("router", python_argv("hrc.cell.router", "--zenoh", str(zconf[zenohcfg.ROUTER]),
                                                    "--listen", endpoint, *extra)))
    if sim:
        procs.append(ProcSpec("sim", python_argv(
            "sim.cell", "--gateway", f"127.0.0.1:{ports.rsi}", "--ati-port", str(ports.rdt),
            "--http-port", str(ports.http), "--scenario", args.scenario,
            "--go-file", str(run_dir / "go"), "--linger", "--report", str(run_dir / "sim-report.json"),
            "--trace", str(run_dir / "robot-trace.csv"), "--cycle-ms", f"{spec.cycle.cycle_ms:g}",
            "--ipoc-step", str(spec.cycle.ipoc_per_cycle),
            *(["--arm-stiffness", str(args.arm_stiffness)] if args.arm_stiffness else []),
            *(a for f in getattr(args, "sensor_fault", ()) for a in ("--sensor-fault", f)),
            *(["--duration", str(args.duration)] if args.duration else []),
            *identify.sim_args(args)), restart=False))
    sensor = ["--sensor", "127.0.0.1", "--rdt-port", str(ports.rdt), "--http-port", str(ports.http)] if sim \
        else ["--sensor", args.sensor]
    svc_args = {
        "sensor_gw": sensor,
        "robot_gw": ["--rsi-bind", args.rsi_bind or f"127.0.0.1:{ports.rsi}"],
        "controller": ["--model", args.model, *identify.controller_args(args)],
        "safety_walls": [],
        "recorder": [],
    }
    if getattr(args, "recordings", None):  # another disk for the recordings
        svc_args["recorder"] = ["--output-dir", str(Path(args.recordings).resolve())]
    netns = dict(args.netns)
    wraps = dict(getattr(args, "wrap", ()))
    for name in SERVICES:
        svc_common = [*common, *(a for e in peer_listen for a in ("--listen", e))]
        if name in netns:  # another "host": reach the router at its address on that network
            svc_common = ["--cell", args.cell, "--connect", as_tls(netns[name][1]), "--mode", "peer",
                          "--listen", "tls/0.0.0.0:0"]
        argv = python_argv(f"services.{name}", *svc_common, "--zenoh", str(zconf[name]),
                           "--config", str(configs[name]), *svc_args[name])
        if name in netns:
            argv = ["ip", "netns", "exec", netns[name][0], *argv]
        argv = [*wraps.get(name, ()), *argv]
        procs.append(ProcSpec(name, argv))
    if sim:
        limit = (args.duration or profiles.duration(simcell.scenario(args.scenario))) + SCENARIO_TAIL_S
    else:
        limit = args.duration or math.inf
    return Plan(run_dir=run_dir, cell=args.cell, sim=sim, endpoint=endpoint, procs=procs, configs=configs,
                drills=Drills(kills=sorted(args.kill), ats=sorted(args.at)), limit_s=limit, spec=spec)


def parse_kill(text: str) -> tuple[float, str]:
    """``SERVICE@SECONDS`` -> (seconds after RSI_ON, service)."""
    name, _, at = text.partition("@")
    want = f"want SERVICE@SECONDS, SERVICE one of {', '.join(SERVICES)}, SECONDS >= 0"
    try:
        t = float(at)
    except ValueError:
        t = math.nan
    if name not in SERVICES or not (t >= 0 and math.isfinite(t)):
        raise argparse.ArgumentTypeError(f"{want}, got {text!r}")
    return t, name


def parse_at(text: str) -> tuple[float, str]:
    """``SECONDS=COMMAND`` -> (seconds after RSI_ON, shell command)."""
    at, sep, command = text.partition("=")
    try:
        t = float(at)
    except ValueError:
        t = None
    if t is None or not (t >= 0 and math.isfinite(t)) or not sep or not command:
        raise argparse.ArgumentTypeError(f"want SECONDS=COMMAND, SECONDS >= 0, got {text!r}")
    return t, command


parse_sensor_fault = parsed_by(simcell.parse_sensor_fault)
"""``KIND@SECONDS[:DURATION]``, checked now (sim.cell's own parser) and passed to the stand-in."""


def parse_wrap(text: str) -> tuple[str, tuple[str, ...]]:
    """``SERVICE=COMMAND`` -> (service, the wrapper's argv, put before the service's own; it must exec
    the service, as env, taskset, faketime or strace do, so that the service keeps its process)."""
    name, sep, command = text.partition("=")
    try:
        argv = tuple(shlex.split(command))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--wrap {text!r}: {exc}") from None
    if name not in SERVICES or not sep or not argv:
        raise argparse.ArgumentTypeError(f"want SERVICE=COMMAND, SERVICE one of {', '.join(SERVICES)}")
    return name, argv


def parse_netns(text: str) -> tuple[str, tuple[str, str]]:
    """``SERVICE=NETNS@ENDPOINT`` -> (service, (netns, router endpoint as seen from there))."""
    name, _, rest = text.partition("=")
    ns, _, endpoint = rest.partition("@")
    if name not in SERVICES or not ns or not endpoint:
        raise argparse.ArgumentTypeError(f"want SERVICE=NETNS@ENDPOINT, SERVICE one of {', '.join(SERVICES)}")
    return name, (ns, endpoint)
