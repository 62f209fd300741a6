"""Every message on the cell's key space, and the key expressions they travel on.

One msgspec Struct per key expression, encoded as MessagePack. All values are SI (m, rad, N,
N m, s); gateways convert at the edge. Every message carries ``seq`` (monotonic per publisher,
starting at 1) and ``stamp_ns`` (``time.time_ns()`` when it was made), so that a reader can count
losses and measure latency. New fields may only be added with defaults (schema evolution).

Vectors of six are ordered ``x y z rx ry rz`` (translation in m, rotation in rad about the
base frame's axes), the order of the paper's axes j = 1..6.
"""

from __future__ import annotations

import secrets
from typing import Annotated, Any, TypeVar

import msgspec

from core.identify_report import IdentifyReport
from core.limits import A_MAX_MPS2, ROT_A_MAX_RADPS2
from core.vectors import ONE6, ZERO6, Intention, Vec3, Vec6, Zone

STATUS_OUT_OF_RANGE = (1 << 27) | (1 << 30)
"""The RDT status bits (gage out of range, F/T out of range) that ForceSample.status and
Wrench.status pass on as the sensor sent them: a reading beyond the sensor's range, so the force is
at least the range (far above any limit) and the numbers are not it. Such a record is invalid (zero
force) and, for the supervisor, an overload: it latches (docs/RDT.md)."""


def out_of_range(status: int) -> bool:
    """Whether an RDT status word says the reading was beyond the sensor's range (saturated)."""
    return bool(status & STATUS_OUT_OF_RANGE)


class ForceSample(msgspec.Struct, frozen=True, array_like=True):
    """One earlier record carried by a Wrench message: what every check of every sample needs."""

    ft_sequence: int  # the sensor's own sample counter (never reset by a request)
    rdt_sequence: int
    force: Vec3  # N, sensor frame, biased like the message's own
    torque: Vec3  # N m, sensor frame
    valid: bool  # False: an error bit in the status; force and torque are zero then
    status: int  # the RDT status word
    recv_ns: int  # time.time_ns() when its datagram was read


class Wrench(msgspec.Struct, frozen=True, tag="wrench", kw_only=True):
    """The newest force/torque sample in the sensor frame, and every record since the last message.

    sensor_gw publishes one per robot cycle (docs/ARCHITECTURE.md, timing): its own fields are the
    newest record; ``earlier`` holds the records between the previous message and this one, oldest
    first, so that every sample the sensor gave reaches the supervisor's force check, the
    controller's overload check and the recording. A reader that wants only the newest force reads
    the message's own fields (a message without ``earlier``, as recorded before, is one record).
    """

    seq: int
    stamp_ns: int
    force: Vec3  # N, sensor frame
    torque: Vec3  # N m, sensor frame
    valid: bool  # False when the record's status carries an error bit: never use as a force
    status: int = 0  # the RDT status word, as received
    rdt_sequence: int = 0
    ft_sequence: int = 0
    recv_ns: int = 0  # time.time_ns() when the datagram was read
    biased: bool = False  # True once a tare has been applied
    earlier: tuple[ForceSample, ...] = ()  # the records since the previous message, oldest first

    def samples(self) -> tuple[ForceSample, ...]:
        """Every record this message carries, oldest first (the earlier ones, then its own)."""
        own = ForceSample(self.ft_sequence, self.rdt_sequence, self.force, self.torque, self.valid,
                          self.status, self.recv_ns)
        return (*self.earlier, own)


class RobotState(msgspec.Struct, frozen=True, tag="robot_state", kw_only=True):
    """The robot's pose at one RSI cycle, published by robot_gw for every <Rob> packet."""

    seq: int
    stamp_ns: int
    ipoc: int  # the robot's own timestamp (ms), echoed in the reply
    pose: Vec6  # RIst: x y z in m, then A B C (rotations about z, y, x) in rad, KUKA order
    delay: int = 0  # <Delay D=...>: the robot's count of late replies
    recv_ns: int = 0  # time.time_ns() when the packet was read
    # What robot_gw commanded in its reply to the previous packet (the model follows the robot):
    last_step: Vec6 = ZERO6  # m and rad, base frame (x y z rx ry rz)
    last_step_ipoc: int = 0  # the IPOC of that packet (0: none yet)
    last_step_source: int = 0  # the IPOC of the approval that step came from (0: a brake, no approval)
    last_wall_gain: Vec6 = ONE6  # ApprovedCommand.wall_gain of the approval that step came from
    braking: bool = False  # that step was a brake (no valid approval), not an approved one
    commanded: Vec6 = ZERO6  # m and rad: sum of every step robot_gw sent since it started


class MotionCommand(msgspec.Struct, frozen=True, tag="motion_command", kw_only=True):
    """The controller's proposal for one RSI cycle, with the admittance state that produced it."""

    seq: int
    stamp_ns: int
    ipoc: int  # the RobotState this answers
    delta: Vec6  # correction for this cycle, base frame: m and rad (x y z rx ry rz)
    epoch: int = 0  # the publisher's run (new_epoch()): seq grows within one run
    velocity: Vec6  # m/s and rad/s after this step
    intention: tuple[Intention, ...] = ()
    b_v: Vec6 = ZERO6  # damping per axis, N s/m or N m s/rad
    m_v: Vec6 = ZERO6  # mass per axis, kg or kg m^2
    tank_energy: Vec6 = ZERO6  # J, energy left in each axis's passivity tank
    wrench_seq: int = 0  # the Wrench used, for end-to-end latency
    wrench_recv_ns: int = 0
    state_recv_ns: int = 0  # RobotState.recv_ns of the state this answers
    model: str = ""


class ApprovedCommand(msgspec.Struct, frozen=True, tag="approved_command", kw_only=True):
    """The only thing robot_gw executes: a correction that safety_walls has checked."""

    seq: int
    stamp_ns: int
    ipoc: int
    delta: Vec6  # m and rad, base frame (x y z rx ry rz)
    epoch: int = 0  # the supervisor's run (new_epoch()); robot_gw follows the heartbeat's
    command_seq: int = 0  # the MotionCommand it came from (0: a hold the supervisor made)
    zones: tuple[Zone, ...] = ()
    scaled: bool = False  # True when a wall or the speed cap changed the step
    wrench_recv_ns: int = 0
    state_recv_ns: int = 0
    # The horizon: the steps approved for the next IPOCs (ipoc + k cycles, k = 1..len(plan)), checked
    # with the braking ramp from the plan's end; past it robot_gw brakes. () : this IPOC only.
    plan: tuple[Vec6, ...] = ()
    last_ipoc: int = 0  # the last IPOC this approval may be executed for (0: ipoc only)
    a_max: float = A_MAX_MPS2  # m/s^2 of the braking ramp the check assumed (robot_gw's must match)
    rot_a_max: float = ROT_A_MAX_RADPS2  # rad/s^2, the same for rotation
    wall_gain: Vec6 = ONE6  # per axis: walled step / step before the walls (eq. 12 factor; 1 inside)


class SafetyStatus(msgspec.Struct, frozen=True, tag="safety_status", kw_only=True):
    """The supervisor's heartbeat, at a fixed rate whether or not commands flow."""

    seq: int
    stamp_ns: int
    ok: bool  # False while any watchdog or limit holds the robot
    latched: bool  # a latched stop: only an explicit reset clears it
    epoch: int = 0  # the supervisor's run (new_epoch()): the one robot_gw accepts approvals from
    zones: tuple[Zone, ...] = ()
    reasons: tuple[str, ...] = ()
    approved: int = 0  # commands approved so far
    vetoed: int = 0  # commands replaced by a hold so far


class Health(msgspec.Struct, frozen=True, tag="health", kw_only=True):
    """A service's answer to a health query: rates, counters and the last error."""

    service: str
    seq: int
    stamp_ns: int
    uptime_s: float
    ok: bool = True
    rates_hz: dict[str, float] = {}
    counters: dict[str, int] = {}
    latency_ms: dict[str, dict[str, float]] = {}  # name -> {"p50": ..., "p99": ..., "max": ...}
    last_error: str = ""
    # What the OS granted the service's cycle thread (its main thread before the cycle starts):
    # "SCHED_FIFO 40", or "SCHED_OTHER nice 0 (SCHED_FIFO 40 asked: not permitted)" (common.runner)
    scheduling: str = ""
    # CPU seconds since start: "process" (every thread), and each subscription's callback by its
    # name (its thread's CPU clock around every call; common.bus.CallbackCpu), with its calls
    cpu_s: dict[str, float] = {}
    calls: dict[str, int] = {}


class Reply(msgspec.Struct, frozen=True, tag="reply", kw_only=True):
    """The answer to a request query (tare, reset): whether it was done, and why not."""

    ok: bool
    detail: str = ""


class ParamChange(msgspec.Struct, frozen=True, tag="param_change", kw_only=True):
    """One live parameter change a service accepted (hrc param set): the controller's law parameters
    on param_change, the supervisor's limits and walls (at rest only) on safety_param_change."""

    name: str  # e.g. translation.b_d (services/controller/params.py), walls.x.hi (safety_walls/params.py)
    old: float
    new: float
    stamp_ns: int  # time.time_ns() when it was accepted; the model blends to it over blend_s
    blend_s: float  # 0: at once (the supervisor's, made at rest)
    by: str = ""  # the identity the request named
    service: str = "controller"  # who accepted it (records made before this field: the controller's)


def new_epoch() -> int:
    """A publisher run's identity: random, non-zero, 63 bits; never derived from a clock, which can step
    back (a supervisor restarted after its host's clock stepped back used to be refused for good)."""
    return secrets.randbits(63) | 1


Message = (Wrench | RobotState | MotionCommand | ApprovedCommand | SafetyStatus | Health | Reply | ParamChange
           | IdentifyReport)

CellName = Annotated[str, msgspec.Meta(pattern=r"^[A-Za-z0-9_\-]+$", min_length=1, max_length=64)]
DEFAULT_CELL = "cell1"
"""The cell name when none is given (--cell, the cell spec's name): one place."""


class Keys:
    """Key expressions of one cell, all under ``hrc/<cell>/``."""

    def __init__(self, cell: str) -> None:
        if not cell or any(c in cell for c in "/*$#?") or cell.strip() != cell:
            raise ValueError(f"cell name {cell!r} is not a single key-expression chunk")
        self.cell = cell
        self.prefix = f"hrc/{cell}"
        self.all = f"{self.prefix}/**"
        self.wrench = f"{self.prefix}/ft/wrench"
        self.tare = f"{self.prefix}/ft/tare"
        self.robot_state = f"{self.prefix}/robot/state"
        self.command = f"{self.prefix}/controller/command"
        self.identify = f"{self.prefix}/controller/identify"  # payload identification's report (JSON)
        self.param_get = f"{self.prefix}/controller/param/get"  # the law parameters (JSON), anyone
        self.param_set = f"{self.prefix}/controller/param/set"  # a live change (JSON), the operator only
        self.param_change = f"{self.prefix}/controller/param/change"  # every accepted change (JSON)
        self.param_change_all = f"{self.prefix}/*/param/change"  # the controller's and the supervisor's
        self.approved = f"{self.prefix}/safety/approved"
        self.safety_status = f"{self.prefix}/safety/status"
        self.safety_reset = f"{self.prefix}/safety/reset"
        self.safety_param_get = f"{self.prefix}/safety/param/get"  # limits and walls (JSON), anyone
        self.safety_param_set = f"{self.prefix}/safety/param/set"  # a change at rest, the operator only
        self.safety_param_change = f"{self.prefix}/safety/param/change"  # every accepted change
        self.alive_all = f"{self.prefix}/alive/*"
        self.health_all = f"{self.prefix}/health/*"

    def alive(self, service: str) -> str:
        """Liveliness token of one service."""
        return f"{self.prefix}/alive/{service}"

    def health(self, service: str) -> str:
        """Health queryable of one service."""
        return f"{self.prefix}/health/{service}"

    def log(self, service: str) -> str:
        """Structured log lines of one service (the recorder keeps them)."""
        return f"{self.prefix}/log/{service}"


SERVICES: tuple[str, ...] = ("sensor_gw", "controller", "safety_walls", "robot_gw", "recorder")
"""The five processes of the cell, by folder name under services/."""

TYPE_BY_TOPIC: dict[str, type[msgspec.Struct]] = {
    "ft/wrench": Wrench,
    "robot/state": RobotState,
    "controller/command": MotionCommand,
    "safety/approved": ApprovedCommand,
    "safety/status": SafetyStatus,
}
"""Message type per key expression, relative to the cell prefix (the dataflow, written once)."""

encoder = msgspec.msgpack.Encoder()
_decoders: dict[type, msgspec.msgpack.Decoder[Any]] = {}
S = TypeVar("S", bound=msgspec.Struct)


def encode(msg: msgspec.Struct) -> bytes:
    """MessagePack bytes of one message."""
    return encoder.encode(msg)


def decoder(kind: type[S]) -> msgspec.msgpack.Decoder[S]:
    """A reusable typed decoder for one message type."""
    dec = _decoders.get(kind)
    if dec is None:
        dec = _decoders[kind] = msgspec.msgpack.Decoder(kind)
    return dec


def decode(data: bytes, kind: type[S]) -> S:
    """Decode and validate one message of a known type; raises msgspec.DecodeError if it is not."""
    return decoder(kind).decode(data)


def decode_or_none(data: bytes, kind: type[S]) -> S | None:
    """Decode one message of a known type, or None for a payload that is not one: a watcher drops it."""
    try:
        return decoder(kind).decode(data)
    except (msgspec.DecodeError, msgspec.ValidationError):
        return None


any_decoder = msgspec.msgpack.Decoder(Message)


def decode_any(data: bytes) -> Message:
    """Decode a message of any cell type by its tag."""
    return any_decoder.decode(data)
