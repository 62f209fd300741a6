"""sensor_gw configuration: one frozen Struct, SI units, bounds in the types.

Each field's description is in its type (the README table is generated from it:
``python -m common.configdoc``).
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import msgspec

from services.sensor_gw.rdt import DEFAULT_ERROR_MASK, RDT_PORT

Port = Annotated[int, msgspec.Meta(ge=1, le=65535)]
Positive = Annotated[float, msgspec.Meta(gt=0)]

_FALLBACK = ("Fallback only, used when the sensor's web server cannot be read (all four of counts_per_force, "
             "counts_per_torque, force_units, torque_units must be given for it to apply; never guessed): ")


def _d(text: str, **bounds: object) -> msgspec.Meta:
    return msgspec.Meta(description=text, **bounds)  # type: ignore[arg-type]


class SensorGwConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Everything sensor_gw reads from its YAML file (``--sensor``/``--rdt-port``/``--http-port``
    override the first three)."""

    RETIRED: ClassVar[dict[str, str]] = {
        "backlog_records": "every record is published now, batched per robot cycle (the supervisor "
                           "checks every one); see max_samples_per_message",
    }

    sensor_host: Annotated[str, _d("Host name or IP address of the ATI sensor (Net F/T, Axia80).",
                                   min_length=1, max_length=253)] = "192.168.1.1"
    rdt_port: Annotated[Port, _d("UDP port of the sensor's RDT server.")] = RDT_PORT
    http_port: Annotated[Port, _d(
        "TCP port of the sensor's web server (netftapi2.xml, netftcalapi.xml).")] = 80
    http_timeout_s: Annotated[float, _d("Timeout of one HTTP GET of the calibration pages, s.",
                                        gt=0, le=30)] = 1.0
    http_attempts: Annotated[int, _d("How many times to try reading the calibration pages before giving up.",
                                     ge=1, le=20)] = 3
    counts_per_force: Annotated[Positive | None, _d(_FALLBACK + "counts per force unit.")] = None
    counts_per_torque: Annotated[Positive | None, _d(_FALLBACK + "counts per torque unit.")] = None
    force_units: Annotated[str | None, _d(
        _FALLBACK + "the force unit as the sensor spells it (N, lbf, kN, ...).")] = None
    torque_units: Annotated[str | None, _d(
        _FALLBACK + "the torque unit as the sensor spells it (N-m, Nm, lbf-in, ...).")] = None
    silence_timeout_s: Annotated[float, _d(
        "Seconds without a record after which the stream is declared silent and the start request re-sent.",
        ge=0.005, le=10)] = 0.05
    start_retry_s: Annotated[float, _d(
        "Shortest interval between two start requests (initial retries and restarts after silence), s.",
        ge=0.005, le=10)] = 0.05
    max_samples_per_message: Annotated[int, _d(
        "Records one Wrench message carries at most (the newest and the earlier ones); a drain that "
        "finds more (after a stall) publishes them in several messages, oldest first: every record "
        "is published, none skipped.", ge=1, le=4096)] = 256
    publish_period_s: Annotated[float, _d(
        "Period of the Wrench messages while no robot state is heard, s; with robot states they "
        "follow the robot's own cycle, publish_lead_s before each state is due.", gt=0, le=0.1)] = 0.004
    publish_lead_s: Annotated[float, _d(
        "How long before the next robot state is due (as sensor_gw hears it) a Wrench message is "
        "published, s: long enough for it to be read, sent and decoded by the controller and the "
        "supervisor before that state. Measured on loopback (hrc up, TLS through the router): 0.6 ms "
        "lost the race (the state came first, the force used was a cycle old, on-time 15 %); 1.5 ms "
        "gave a newest-sample age of 1.6 ms p50 at the robot's packet and on-time 96 %.",
        ge=0, le=0.01)] = 0.0015
    error_mask: Annotated[int, _d(
        "Status bits that make a record invalid (published with valid=False). Default: every named "
        "Axia error bit; see docs/RDT.md.", ge=1, le=0xFFFFFFFF)] = DEFAULT_ERROR_MASK
    tare_mode: Annotated[Literal["software", "sensor"], _d(
        "Tare when asked without a mode: software (average of the last tare_samples valid samples, "
        "subtracted in the gateway) or sensor (RDT command 0x0042, applied inside the sensor).")] = "software"
    tare_samples: Annotated[int, _d("Valid samples averaged by a software tare.", ge=1, le=100000)] = 64
    tare_at_start: Annotated[bool, _d(
        "Tare once (software, tare_samples valid samples) right after streaming starts. Off by default: "
        "an unexpected automatic bias with a load on the sensor hides that load.")] = False
    health_window_s: Annotated[float, _d(
        "Seconds over which health rates and processing-time percentiles are computed.",
        ge=0.1, le=60)] = 1.0
    min_published_share: Annotated[float, _d(
        "Health is not ok while, over the last 0.2 s, fewer than this share of the records the sensor "
        "numbered (received + lost) were published: consumers are getting far less than the sensor sends.",
        ge=0, le=1)] = 0.5
    socket_rcvbuf_bytes: Annotated[int, _d(
        "Bytes of kernel receive buffer to ask for (0: the system default, often 208 KiB, which a "
        "0.2 s stall at 7.8 kHz overflows). The kernel caps it at net.core.rmem_max; health shows "
        "what was granted (rcvbuf_bytes) and what the kernel dropped (kernel_drops).",
        ge=0, le=64 * 1024 * 1024)] = 4 * 1024 * 1024
    realtime: Annotated[bool, _d(
        "SCHED_FIFO for the read loop and Zenoh's threads (below robot_gw's 40 and the supervisor's 38: "
        "a late wrench makes the supervisor hold); carries on at normal priority where refused.")] = True
    rt_priority: Annotated[int, _d("SCHED_FIFO priority of the read loop.", ge=2, le=99)] = 37

    def __post_init__(self) -> None:
        given = [self.counts_per_force, self.counts_per_torque, self.force_units, self.torque_units]
        if any(v is not None for v in given) and not all(v is not None for v in given):
            raise ValueError("counts_per_force, counts_per_torque, force_units and torque_units "
                             "must be given together (or not at all)")
