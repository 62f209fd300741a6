"""``hrc kuka-files --out DIR``: the robot side of RSI as files, from the configs the services run.

Writes RSI_EthernetConfig.xml (robot_gw's address and port, SENTYPE, the elements robot_gw reads
and writes, HOLDON="0" on the correction, the ETHERNET object's Timeout as a note), the KRL program
for the cell spec's cycle (``RSI_ON(#RELATIVE, #IPO_FAST)`` at 4 ms, ``#IPO`` at 12 ms) and a README
saying where each goes on the controller and what to check, the way the public KUKA RSI drivers
ship their krl/ folder. Every value is read with the loaders the services use (robot_gw's config
and the cell spec it names); nothing is typed twice. The RSI context itself (.rsix, built in
RSIVisual) is not written: its settings are listed in the program's header and the README.

The rendering is pure (:func:`robot_side` builds a :class:`RobotSide`, the ``render_*`` functions
turn it into text); :func:`run` is the shell. A bad input is refused with exit 2, one line naming
the file and field (or option) and the reason.
"""

from __future__ import annotations

import argparse
import ipaddress
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import msgspec

from common import runner
from common.cell import CELL_FILE, CellSpec, cell_path, load_cell, load_service
from common.config import ConfigError, read_mapping
from common.runner import EXIT_OK, Refusal
from core.units import DEG_PER_RAD, MM_PER_M
from services.robot_gw.config import RobotGwConfig
from services.robot_gw.rsi import CART_KEYS

PROG = "hrc kuka-files"
ETHERNET_FILE = "RSI_EthernetConfig.xml"
README_FILE = "README.md"
DEFAULT_PROGRAM = "hrc_handguide"
DEFAULT_TIMEOUT = 100
"""Late cycles in a row before RSI stops (KSS29002): KUKA's example value, 0.4 s at 4 ms."""
MAX_TIMEOUT = 10000
MAX_CHANNELS = 64
"""An RSI ETHERNET object has at most 64 input and 64 output channels."""
IPO_MODES: tuple[tuple[float, str], ...] = ((0.004, "#IPO_FAST"), (0.012, "#IPO"))
"""The RSI cycles a KRC4 offers (s) and the RSI_ON argument of each."""
KRL_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,23}$")  # KRL names: at most 24 characters
SEND_TAGS: tuple[tuple[str, str], ...] = (
    ("DEF_RIst", "DOUBLE"), ("DEF_RSol", "DOUBLE"), ("DEF_Delay", "LONG"))
"""What robot_gw reads from each <Rob> (docs/RSI.md): the actual pose, the set-point, the late count.
IPOC is in every packet without being listed."""
STOP_TAG = "Stop"
SENSOR_INTERFACE = r"C:\KRC\ROBOTER\Config\User\Common\SensorInterface"
PROGRAM_DIR = r"KRC:\R1\Program"


@dataclass(frozen=True)
class ReceiveExtra:
    """One RECEIVE element besides the correction: ``Stop`` (text form) or ``DiO.A1`` (attribute form)."""

    tag: str
    rsi_type: str  # BOOL, LONG or DOUBLE
    attribute: str | None = None  # the attribute of a dotted tag; None: the element's text

    @property
    def rsi_tag(self) -> str:
        """The TAG as RSI_EthernetConfig.xml writes it."""
        return self.tag if self.attribute is None else f"{self.tag}.{self.attribute}"


@dataclass(frozen=True)
class Box:
    """The cell spec's outer walls, in RSI's units: x y z in mm, the orientation reach in deg."""

    lo_mm: tuple[float, float, float]
    hi_mm: tuple[float, float, float]
    centre: tuple[float, float, float, float, float, float]  # X Y Z mm, A B C deg: the walls' centre
    rot_reach_deg: tuple[float, float, float]  # outer orientation wall, deg from the centre, per coordinate


@dataclass(frozen=True)
class RobotSide:
    """Everything the robot-side files say, each value taken from robot_gw's config or the cell spec."""

    cell: str
    program: str
    cycle_s: float
    ipo_mode: str
    ip: str
    port: int
    sen_type: str
    correction_tag: str
    extras: tuple[ReceiveExtra, ...]
    timeout_cycles: int
    max_step_mm: float
    max_step_deg: float
    walls: Box | None
    sources: tuple[str, ...]  # the files the values came from, for the headers

    @property
    def timeout_s(self) -> float:
        """How long the robot runs on without a reply before RSI stops."""
        return self.timeout_cycles * self.cycle_s

    @property
    def loopback(self) -> bool:
        """True if the address is loopback: only a stand-in on robot_gw's host can send there."""
        return ipaddress.IPv4Address(self.ip).is_loopback


def ipo_mode(cycle_s: float) -> str | None:
    """The RSI_ON interpolation mode of an RSI cycle, or None if no KUKA runs RSI at that cycle."""
    for s, mode in IPO_MODES:
        if math.isclose(cycle_s, s, rel_tol=0.0, abs_tol=1e-9):
            return mode
    return None


def _rsi_type(tag: str, value: str, where: str) -> str:
    """The RSI TYPE of a fixed reply value robot_gw sends; Refusal if the file cannot say it."""
    text = value.strip()
    try:
        number = float(text)
    except ValueError:
        raise Refusal(f"{where}: {value!r} is not a number: RSI RECEIVE elements robot_gw writes are "
                      "BOOL, LONG or DOUBLE (STRING elements are not sent)") from None
    if number != 0.0:
        raise Refusal(f"{where}: {value!r}: an RSI_EthernetConfig.xml carries no value, and robot_gw reading "
                      "it sends 0 in every reply; set it to 0 here, or leave the element out")
    if tag == STOP_TAG:
        return "BOOL"
    return "LONG" if re.fullmatch(r"[+-]?[0-9]+", text) else "DOUBLE"


def receive_extras(cfg: RobotGwConfig, source: str) -> tuple[ReceiveExtra, ...]:
    """robot_gw's extra reply elements as RECEIVE entries (one per text element or attribute)."""
    out: list[ReceiveExtra] = []
    for i, e in enumerate(cfg.extras):
        where = f"{source}: $.extras[{i}]"
        if e.tag == cfg.correction_tag or e.tag == "IPOC":
            raise Refusal(f"{where}.tag: {e.tag!r} is the correction or the IPOC, not an extra")
        if e.attributes:
            if e.text is not None:
                raise Refusal(f"{where}: both text and attributes: RSI_EthernetConfig.xml has one or "
                              "the other")
            for name, value in e.attributes.items():
                out.append(ReceiveExtra(e.tag, _rsi_type(e.tag, value, f"{where}.attributes.{name}"), name))
        else:
            out.append(ReceiveExtra(e.tag, _rsi_type(e.tag, e.text or "0", f"{where}.text")))
    tags = [x.rsi_tag for x in out]
    dup = sorted({t for t in tags if tags.count(t) > 1})
    if dup:
        raise Refusal(f"{source}: $.extras: {', '.join(dup)} twice")
    if len(CART_KEYS) + len(out) > MAX_CHANNELS:
        raise Refusal(f"{source}: $.extras: {len(out)} elements and the six corrections are more than "
                      f"the {MAX_CHANNELS} channels of an RSI ETHERNET object")
    return tuple(out)


def wall_box(spec: CellSpec) -> Box | None:
    """The outer walls of the cell spec in mm and deg (None: the spec has no walls yet)."""
    w = spec.walls
    if w is None:
        return None
    pos = w.position
    centre_pos = tuple((a.lo + a.hi) / 2 * MM_PER_M for a in pos)
    centre_abc = tuple(v * DEG_PER_RAD for v in w.centre_abc)
    reach = tuple(max(abs(a.lo - a.margin), abs(a.hi + a.margin)) * DEG_PER_RAD for a in w.orientation)
    return Box(lo_mm=tuple((a.lo - a.margin) * MM_PER_M for a in pos),  # type: ignore[arg-type]
               hi_mm=tuple((a.hi + a.margin) * MM_PER_M for a in pos),  # type: ignore[arg-type]
               centre=(*centre_pos, *centre_abc),  # type: ignore[arg-type]
               rot_reach_deg=reach)  # type: ignore[arg-type]


def robot_side(cfg: RobotGwConfig, *, rsi_bind: str, bind_source: str, spec_source: str, config_source: str,
               timeout_cycles: int = DEFAULT_TIMEOUT, program: str = DEFAULT_PROGRAM) -> RobotSide:
    """What the files will say, from robot_gw's loaded config; Refusal (field path, reason) if unusable.

    ``rsi_bind`` is where robot_gw listens (its config's, or the --rsi-bind it is started with),
    ``bind_source`` says which; the other sources name the files for the messages and headers.
    """
    spec = cfg.cell
    mode = ipo_mode(spec.cycle.cycle_s)
    if mode is None:
        raise Refusal(f"{spec_source}: $.cycle.cycle_s: {spec.cycle.cycle_s:g} s is no RSI cycle: "
                      "0.004 (#IPO_FAST) or 0.012 (#IPO)")
    ms = round(spec.cycle.cycle_s * 1000)
    if spec.cycle.ipoc_per_cycle != ms:
        raise Refusal(f"{spec_source}: $.cycle.ipoc_per_cycle: {spec.cycle.ipoc_per_cycle} is a simulator's "
                      f"clock; a KUKA's IPOC counts ms ({ms} per {ms} ms cycle), and robot_gw holds the "
                      "robot "
                      "still while the IPOC stream does not match the spec")
    host, sep, port_text = rsi_bind.rpartition(":")
    if not sep or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise Refusal(f"{bind_source}: {rsi_bind!r} is not HOST:PORT")
    try:
        ip = ipaddress.IPv4Address(host)
    except ValueError:
        raise Refusal(f"{bind_source}: {host!r}: IP_NUMBER needs robot_gw's IPv4 address (the robot "
                      "resolves no names)") from None
    if ip.is_unspecified:
        raise Refusal(f"{bind_source}: {host} listens on every address, which gives the robot none to send "
                      "to: give robot_gw's robot-facing address (--rsi-bind)")
    if not 1 <= timeout_cycles <= MAX_TIMEOUT:
        raise Refusal(f"--timeout: {timeout_cycles}: late cycles in a row, 1 to {MAX_TIMEOUT}")
    if not KRL_NAME.match(program):
        raise Refusal(f"--program: {program!r} is not a KRL name (a letter or _, then letters, digits or _, "
                      "at most 24 characters)")
    return RobotSide(
        cell=spec.name, program=program, cycle_s=spec.cycle.cycle_s, ipo_mode=mode, ip=str(ip),
        port=int(port_text), sen_type=cfg.sen_type, correction_tag=cfg.correction_tag,
        extras=receive_extras(cfg, config_source), timeout_cycles=timeout_cycles,
        max_step_mm=cfg.max_step_mm, max_step_deg=cfg.max_step_deg, walls=wall_box(spec),
        sources=tuple(dict.fromkeys((config_source, spec_source))),
    )


def timeout_comment(side: RobotSide) -> str:
    """The Timeout note of RSI_EthernetConfig.xml (the stand-in reads it: ``Timeout N:``)."""
    return (f"<!-- Timeout {side.timeout_cycles}: the ETHERNET object's Timeout, set in the RSI context "
            f"{side.program}: late cycles in a row before RSI stops with KSS29002 "
            f"({side.timeout_s:.2f} s at {side.cycle_s * 1000:g} ms). This file has no Timeout of its "
            "own. -->")


def render_ethernet_config(side: RobotSide) -> str:
    """RSI_EthernetConfig.xml: where the robot sends, what it sends, what it takes back."""
    def element(tag: str, kind: str, indx: str, holdon: bool) -> str:
        hold = ' HOLDON="0"' if holdon else ""
        return f"      <ELEMENT TAG={quoteattr(tag)} TYPE={quoteattr(kind)} INDX={quoteattr(indx)}{hold} />"

    send = [element(tag, kind, "INTERNAL", False) for tag, kind in SEND_TAGS]
    receive = [element(f"{side.correction_tag}.{k}", "DOUBLE", str(i + 1), True)
               for i, k in enumerate(CART_KEYS)]
    receive += [element(x.rsi_tag, x.rsi_type, str(len(CART_KEYS) + i + 1), True)
                for i, x in enumerate(side.extras)]
    lines = [
        "<ROOT>",
        f"  <!-- Written by `hrc kuka-files` for cell {escape(side.cell)} from "
        f"{escape(', '.join(side.sources))}:"
        " regenerate it rather than edit it. -->",
        "  <CONFIG>",
        f"    <IP_NUMBER>{escape(side.ip)}</IP_NUMBER>  <!-- robot_gw's rsi_bind address -->",
        f"    <PORT>{side.port}</PORT>  <!-- robot_gw's rsi_bind port -->",
        f"    <SENTYPE>{escape(side.sen_type)}</SENTYPE>  "
        "<!-- robot_gw's sen_type: <Sen Type=...> of every reply -->",
        "    <ONLYSEND>FALSE</ONLYSEND>  <!-- robot_gw answers every packet -->",
        f"    {timeout_comment(side)}",
        "  </CONFIG>",
        "  <SEND>  <!-- what robot_gw reads from each <Rob>; the controller adds IPOC to every packet -->",
        "    <ELEMENTS>",
        *send,
        "    </ELEMENTS>",
        "  </SEND>",
        "  <RECEIVE>  <!-- HOLDON=\"0\": a late reply is a zero correction, never a repeat of the last "
        "one -->",
        "    <ELEMENTS>",
        *receive,
        "    </ELEMENTS>",
        "  </RECEIVE>",
        "</ROOT>",
    ]
    return "\n".join(lines) + "\n"


def _mm(v: float) -> str:
    return f"{v:.1f}"


def limits_comment(side: RobotSide) -> list[str]:
    """The POSCORR settings (the integrator's, in the RSI context) as KRL comment lines."""
    lines = [
        "; POSCORR (in the RSI context, not set by this program): relative corrections in the base",
        "; frame, its limits = your workspace, relative to the pose at RSI_ON. KUKA's example of",
        "; +-5 mm / 5 deg stops hand-guiding almost at once; no limit gives up this second line of defence.",
    ]
    b = side.walls
    if b is None:
        lines.append("; The cell spec has no walls yet: safety_walls refuses to start without them.")
    else:
        lines += [
            "; The cell spec's outer walls (base frame): "
            + ", ".join(f"{ax} {_mm(lo)} .. {_mm(hi)} mm"
                        for ax, lo, hi in zip("XYZ", b.lo_mm, b.hi_mm, strict=True)),
            "; orientation up to " + " / ".join(f"{v:.1f}" for v in b.rot_reach_deg)
            + " deg from A B C = " + " ".join(f"{v:.1f}" for v in b.centre[3:]) + " deg:",
            ";   LowerLimX..Z / UpperLimX..Z = these bounds minus the start pose (or tighter),",
            ";   MaxRotAngle no more than the largest orientation reach.",
        ]
    lines.append(f"; robot_gw itself never sends more than {side.max_step_mm:g} mm / "
                 f"{side.max_step_deg:g} deg "
                 "per cycle (max_step_mm, max_step_deg).")
    return lines


def render_krl(side: RobotSide) -> str:
    """The KRL program (.src): start pose, RSI context, RSI_ON in relative mode at the spec's cycle."""
    ms = side.cycle_s * 1000
    stop = [";   STOP      its input from ETHERNET output 7 (Stop): <Stop>1</Stop> ends RSI_MOVECORR"] \
        if any(x.tag == STOP_TAG for x in side.extras) else []
    centre = ""
    if side.walls is not None:
        c = side.walls.centre
        centre = (f"; The walls' centre is X {_mm(c[0])} Y {_mm(c[1])} Z {_mm(c[2])} mm, "
                  f"A {c[3]:.1f} B {c[4]:.1f} C {c[5]:.1f} deg.")
    lines = [
        "&ACCESS RVP",
        "&REL 1",
        f"DEF {side.program}( )",
        f"; Hand-guiding under RSI for cell {side.cell}: written by `hrc kuka-files` from",
        f"; {', '.join(side.sources)}. Regenerate it rather than edit it.",
        ";",
        f"; The RSI context {side.program} (RSIVisual; build it once, see README.md):",
        f";   ETHERNET  ConfigFile {ETHERNET_FILE}, Timeout {side.timeout_cycles} "
        f"({side.timeout_s:.2f} s at {ms:g} ms)",
        ";   POSCORR   its inputs 1-6 from ETHERNET outputs 1-6 (X Y Z A B C of "
        f"{side.correction_tag})",
        *stop,
        ";",
        *limits_comment(side),
        "",
        "DECL INT ret",
        "DECL INT CONTID",
        "",
        "  ; the standard initialisation (KUKA's INI fold)",
        "  GLOBAL INTERRUPT DECL 3 WHEN $STOPMESS==TRUE DO IR_STOPM ( )",
        "  INTERRUPT ON 3",
        "  BAS (#INITMOV, 0)",
        "",
        "  ; Start pose: inside the walls, the part free of obstacles. $POS_ACT only makes the BCO run:",
        "  ; teach your start pose and use it here.",
        *(f"  {c}" for c in [centre] if c),
        "  PTP $POS_ACT",
        "",
        f"  ret = RSI_CREATE(\"{side.program}.rsix\", CONTID, TRUE)  ; RSI 4.x; RSI 3.x: \"{side.program}\"",
        "  IF (ret <> RSIOK) THEN",
        "    HALT",
        "  ENDIF",
        "  ; robot_gw must be running (healthy) now: the first packet goes out at RSI_ON",
        f"  ret = RSI_ON(#RELATIVE, {side.ipo_mode})  ; relative corrections, one packet every {ms:g} ms",
        "  IF (ret <> RSIOK) THEN",
        "    HALT",
        "  ENDIF",
        "  ; follows the corrections until RSI stops (Stop, Timeout KSS29002, an error)",
        "  RSI_MOVECORR()",
        "  ret = RSI_OFF()",
        "  IF (ret <> RSIOK) THEN",
        "    HALT",
        "  ENDIF",
        "  PTP $POS_ACT",
        "END",
    ]
    return "\r\n".join(lines) + "\r\n"  # the controller's editor writes CR LF


def render_readme(side: RobotSide) -> str:
    """README.md of the output folder: where each file goes, and what to check before RSI_ON."""
    src = f"{side.program}.src"
    stop = [f"- `Stop` (RECEIVE, INDX {len(CART_KEYS) + 1 + [x.tag for x in side.extras].index(STOP_TAG)}) "
            "into a STOP object: `<Stop>1</Stop>` ends the motion (robot_gw sends 0)."] \
        if any(x.tag == STOP_TAG for x in side.extras) else []
    warn = [f"- **{side.ip} is loopback**: only a stand-in on robot_gw's own host can send there "
            "(`python -m sim.kuka --rsi-config RSI_EthernetConfig.xml`). For the robot, give "
            "`--rsi-bind` robot_gw's robot-facing address."] if side.loopback else []
    lines = [
        f"# Robot-side files for cell {side.cell}",
        "",
        f"Written by `hrc kuka-files` from {', '.join(f'`{s}`' for s in side.sources)}. "
        "Regenerate them after "
        "a change there; do not edit them by hand. docs/DEPLOY.md has the whole checklist.",
        "",
        "| file | where it goes on the controller |",
        "| --- | --- |",
        f"| `{ETHERNET_FILE}` | `{SENSOR_INTERFACE}\\` (the ETHERNET object's ConfigFile names it); "
        "give the same "
        "file to robot_gw (`rsi_config:` in its YAML or `--rsi-config`), which then takes SENTYPE and the "
        "elements from it and refuses it if HOLDON is not 0 |",
        f"| `{src}` | `{PROGRAM_DIR}\\`; select it and run it in T1 first, at reduced override |",
        f"| `{side.program}.rsix` (not written here) | `{SENSOR_INTERFACE}\\`: "
        "build the RSI context in RSIVisual: "
        f"an ETHERNET object (ConfigFile `{ETHERNET_FILE}`, Timeout {side.timeout_cycles}) whose outputs 1-6 "
        "go into a POSCORR object (relative, base frame, limits as in the program's header) |",
        "",
        "Check before RSI_ON:",
        f"- robot_gw listens on {side.ip}:{side.port} (`IP_NUMBER`, `PORT`) and is healthy "
        "(`hrc health robot_gw`) before the program reaches RSI_ON; the controller's RSI address "
        "(RSI-Network) is on that subnet, and robot_gw's `robot_ip` is that address.",
        f"- SENTYPE `{side.sen_type}` is robot_gw's `sen_type`; the correction is `{side.correction_tag}` "
        "X Y Z A B C with HOLDON=\"0\" (a late reply holds still instead of repeating the last step).",
        f"- The cycle: `RSI_ON(#RELATIVE, {side.ipo_mode})`, {side.cycle_s * 1000:g} ms, is the cell spec's "
        "`cycle.cycle_s`; if the robot runs another, robot_gw holds it still and says so.",
        f"- Timeout {side.timeout_cycles} late cycles in a row ({side.timeout_s:.2f} s) in the ETHERNET "
        "object; "
        "a restarted robot_gw needs the program started again (RSI stopped with KSS29002).",
        "- POSCORR limits set to your workspace (the program's header lists the cell spec's outer walls).",
        *stop,
        *warn,
    ]
    return "\n".join(lines) + "\n"


def render_all(side: RobotSide) -> dict[str, str]:
    """Every file of the output folder: name -> text."""
    return {ETHERNET_FILE: render_ethernet_config(side), f"{side.program}.src": render_krl(side),
            README_FILE: render_readme(side)}


# -- the shell ------------------------------------------------------------------------------------
def load_inputs(args: argparse.Namespace) -> tuple[RobotGwConfig, str, str]:
    """robot_gw's config as robot_gw loads it, and the names of its file and of its cell spec."""
    if args.robot_gw_config is None and args.cell_spec is None:
        raise Refusal("give --robot-gw-config (robot_gw's YAML, which names its cell spec) or --cell-spec")
    try:
        if args.robot_gw_config is None:
            spec = load_cell(args.cell_spec)
            cfg = msgspec.structs.replace(load_service(None, RobotGwConfig), cell=spec)
            return cfg, "robot_gw's defaults", str(args.cell_spec)
        ref = read_mapping(args.robot_gw_config).get("cell", CELL_FILE)
        cfg = load_service(args.robot_gw_config, RobotGwConfig, args.cell)
    except ConfigError as exc:
        raise Refusal(str(exc)) from None
    spec_path = str(cell_path(args.robot_gw_config, ref))
    if args.cell_spec is not None:
        try:
            other = load_cell(args.cell_spec)
        except ConfigError as exc:
            raise Refusal(str(exc)) from None
        if other != cfg.cell:
            raise Refusal(f"--cell-spec {args.cell_spec}: not the cell spec robot_gw's config names "
                          f"({spec_path}): robot_gw would run with that one")
    return cfg, str(args.robot_gw_config), spec_path


def run(args: argparse.Namespace) -> int:
    """Load, refuse or write the files; print what was written."""
    try:
        cfg, config_source, spec_source = load_inputs(args)
        bind, bind_source = (args.rsi_bind, "--rsi-bind") if args.rsi_bind else \
            (cfg.rsi_bind, f"{config_source}: $.rsi_bind")
        side = robot_side(cfg, rsi_bind=bind, bind_source=bind_source, spec_source=spec_source,
                          config_source=config_source, timeout_cycles=args.timeout, program=args.program)
        out = Path(args.out)
        try:
            out.mkdir(parents=True, exist_ok=True)
            files = render_all(side)
            for name, text in files.items():
                (out / name).write_bytes(text.encode("ascii", "xmlcharrefreplace"))
        except OSError as exc:
            raise Refusal(f"--out {out}: {exc.strerror or exc}") from None
    except Refusal as exc:
        return runner.refuse(PROG, exc)
    for name in files:
        print(out / name)
    if cfg.rsi_config:
        print(f"{PROG}: note: robot_gw's config names rsi_config {cfg.rsi_config}: put {ETHERNET_FILE} there "
              "(robot_gw takes SENTYPE and the elements from that file)", file=sys.stderr)
    if side.loopback:
        print(f"{PROG}: note: {side.ip} is loopback: for a stand-in on this host only; a robot needs "
              "robot_gw's robot-facing address (--rsi-bind)", file=sys.stderr)
    if side.walls is None:
        print(f"{PROG}: note: the cell spec has no walls: the POSCORR limits in the program's header are "
              "left to you", file=sys.stderr)
    return EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``hrc kuka-files`` to the umbrella command."""
    p = sub.add_parser("kuka-files",
                       help="the robot's RSI_EthernetConfig.xml and KRL program, from the configs",
                       description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, metavar="DIR", help="folder to write the files into")
    p.add_argument("--robot-gw-config", metavar="FILE",
                   help="robot_gw's YAML (e.g. deploy/config/robot_gw.yaml); its cell spec is the one "
                        "it names")
    p.add_argument("--cell-spec", metavar="FILE",
                   help="the cell spec; alone: robot_gw's defaults with it; with --robot-gw-config: must be "
                        "the spec that config names")
    p.add_argument("--cell", default=None,
                   help="refuse a cell spec for another cell (as the services' --cell)")
    p.add_argument("--rsi-bind", metavar="HOST:PORT",
                   help="robot_gw's RSI address if it is started with --rsi-bind (HRC_RSI_BIND in compose); "
                        "default: its config's rsi_bind")
    p.add_argument("--timeout", type=int, default=DEFAULT_TIMEOUT, metavar="CYCLES",
                   help=f"the ETHERNET object's Timeout, late cycles in a row (default {DEFAULT_TIMEOUT})")
    p.add_argument("--program", default=DEFAULT_PROGRAM, help=f"KRL program and RSI context name "
                                                              f"(default {DEFAULT_PROGRAM})")
    p.set_defaults(func=run)
