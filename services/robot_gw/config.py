"""robot_gw configuration: one frozen Struct, validated at start (common.cell.load_service).

The cycle and the acceleration limits are the cell's (cell.yaml, common/cell.py); this file keeps
what only the gateway sets. Each field's description is in its type (the README table is generated
from it: ``python -m common.configdoc``).
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar

import msgspec

from common.cell import CellConfig

XmlName = Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$", max_length=64)]


def _d(text: str, **bounds: Any) -> msgspec.Meta:
    return msgspec.Meta(description=text, **bounds)


class ExtraElement(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One fixed element sent in every reply: text form <Stop>0</Stop> or attribute form <DiO A1="0"/>."""

    tag: Annotated[XmlName, _d("Element name, e.g. Stop, DiO, FREE")]
    text: Annotated[str | None, _d("Element text, e.g. 0")] = None
    attributes: Annotated[dict[XmlName, str], _d("Attribute form, e.g. {A1: '0'}")] = {}


class RobotGwConfig(CellConfig, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Everything robot_gw needs; translations per cycle in mm and rotations in deg, as RSI speaks."""

    MOVED: ClassVar[dict[str, str]] = {
        "cycle_s": "cycle.cycle_s", "ipoc_per_cycle": "cycle.ipoc_per_cycle",
        "a_max": "limits.a_max", "rot_a_max": "limits.rot_a_max",
    }

    rsi_bind: Annotated[str, _d(
        "Where to receive the robot's packets, HOST:PORT (the IP_NUMBER/PORT of RSI_EthernetConfig.xml). "
        "Loopback by default: nothing on a network reaches the gateway until the integrator names the "
        "robot-facing interface (e.g. 192.168.1.25:49152). --rsi-bind overrides this.",
        pattern=r"^[^:\s]+:[0-9]{1,5}$")] = "127.0.0.1:49152"
    robot_ip: Annotated[str, _d(
        "Accept packets only from this source IP (the controller's RSI address, a dotted IPv4 literal: "
        "it is compared with the datagram's source). Empty: lock to the source of the first valid "
        "packet, for the process's life; packets from others are counted foreign.",
        pattern=r"^$|^(25[0-5]|2[0-4][0-9]|1[0-9][0-9]|[1-9]?[0-9])(\.(25[0-5]|2[0-4][0-9]|1[0-9][0-9]|[1-9]?[0-9])){3}$"
    )] = ""
    rsi_config: Annotated[str, _d(
        "The robot's RSI_EthernetConfig.xml: if given, Sen Type, the correction tag and the extra RECEIVE "
        "elements are read from it (overriding sen_type, correction_tag and extras). --rsi-config overrides."
    )] = ""
    allow_holdon: Annotated[bool, _d(
        "Accept an RSI_EthernetConfig.xml whose correction elements have HOLDON=\"1\". Refused by default: "
        "the robot then repeats the last correction on every late cycle, so if robot_gw dies mid-motion "
        "the robot keeps moving at the last speed until its Timeout (0.4 s at 4 ms). See docs/RSI.md."
    )] = False
    sen_type: Annotated[str, _d(
        "<Sen Type=...> of every reply; must equal SENTYPE in the robot's config or RSI stops.",
        pattern=r"^[A-Za-z0-9_\-]+$", max_length=64)] = "ImFree"
    correction_tag: Annotated[XmlName, _d(
        "Element that carries the relative Cartesian correction as attributes X Y Z A B C.")] = "RKorr"
    extras: Annotated[tuple[ExtraElement, ...], _d(
        "Extra elements included in every reply, after the correction: {tag: Stop, text: '0'} or "
        "{tag: DiO, attributes: {A1: '0'}}.")] = ()
    decimals: Annotated[int, _d(
        "Decimals of every correction value on the wire (the real examples use 4 to 6).", ge=1, le=9)] = 4
    wait_budget: Annotated[float, _d(
        "How long to wait for this IPOC's approved command, as a fraction of the cycle (2.0 ms at 4 ms); "
        "then the newest approval's horizon, else braking. Measured on a quiet 2-core machine, 90 s "
        "each: 0.4 gave on-time 99.18 %, 0.5 99.97 % (reply p99 1.78 ms), 0.6 99.98 % (reply p99 2.14 ms).",
        ge=0.0, le=0.8)] = 0.5
    max_age_cycles: Annotated[int, _d(
        "An approval is executed for at most this many cycles after its own IPOC (its horizon may be "
        "shorter).", ge=0, le=10)] = 4
    max_step_mm: Annotated[float, _d(
        "Hard per-cycle limit on each translation component and on the translation norm, mm/cycle. "
        "250 mm/s hand-guiding at 4 ms is 1.0 mm per cycle; 1.5 leaves a 50 % margin. Scale for 12 ms.",
        gt=0.0, le=20.0)] = 1.5
    max_step_deg: Annotated[float, _d(
        "Hard per-cycle limit on each rotation component and on the rotation norm, deg/cycle (62.5 deg/s).",
        gt=0.0, le=5.0)] = 0.25
    heartbeat_stale_s: Annotated[float, _d(
        "The supervisor's heartbeat (SafetyStatus) older than this, s, means no supervisor: hold.",
        gt=0.0, le=2.0)] = 0.1
    require_status_ok: Annotated[bool, _d(
        "Also hold while the heartbeat says ok=False (the supervisor's commands are holds then anyway)."
    )] = False
    max_packet_bytes: Annotated[int, _d(
        "Datagrams longer than this are refused before parsing, bytes.", ge=512, le=65507)] = 32768
    realtime: Annotated[bool, _d(
        "Ask for SCHED_FIFO for the cycle thread, Zenoh's threads one below (a message is printed if the "
        "OS refuses; it carries on)."
    )] = True
    rt_priority: Annotated[int, _d("SCHED_FIFO priority of the cycle thread.", ge=1, le=99)] = 40
    cpu: Annotated[int, _d(
        "Pin the process to this CPU (-1: leave the affinity alone).", ge=-1, le=1023)] = -1
    gc_every_cycles: Annotated[int, _d(
        "Run a young-generation garbage collection in idle slack every this many cycles (gc is disabled).",
        ge=1, le=100000)] = 250
    latency_window: Annotated[int, _d(
        "Reply latency samples kept for the health percentiles.", ge=100, le=1000000)] = 5000
