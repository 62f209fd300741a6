"""The veto path end to end: a misbehaving controller against the real supervisor and robot_gw.

The test plays the controller (and the sensor): it answers every RobotState with commands that
are too fast, that drive into the outer wall, and finally carry NaN. safety_walls and robot_gw
run as real processes over real Zenoh; the KUKA stand-in is the robot, over real UDP. What the
robot was told to do, cycle by cycle, must never exceed the speed cap, never pass the outer wall
and never move after the NaN until an explicit reset.
"""

from __future__ import annotations

import itertools
import math
import socket
import subprocess
import threading
import time
from pathlib import Path

import pytest
import yaml
import zenoh

from common.bus import inline, query_one
from common.messages import Keys, MotionCommand, Reply, RobotState, Wrench, decode, encode
from common.procs import free_port
from sim.kuka import KukaOptions, KukaStandIn
from tests.cellspec import write_cell
from tests.procs import start, stop

pytestmark = pytest.mark.slow

TS = 0.004
X0_MM = 1000.0
INNER_MM, MARGIN_MM = 300.0, 50.0  # inner wall at +-300 mm around the start, outer 50 mm further
CAP_MM = 0.25 * TS * 1000.0  # 250 mm/s: 1 mm per cycle
RAMP_MM = 2.0 * TS * TS * 1000.0  # a_max * ts^2 (core.limits): the braking ramp, mm per cycle
START = (X0_MM, 0.0, 1000.0, 0.0, 0.0, 180.0)


def write_configs(tmp: Path, cell: str) -> Path:
    x0, y0, z0 = X0_MM / 1000.0, 0.0, 1.0

    def axis(c: float, half: float, margin: float, h: float) -> dict:
        return {"lo": c - half, "hi": c + half, "margin": margin, "h": h}

    inner, margin = INNER_MM / 1000.0, MARGIN_MM / 1000.0
    safety = {
        "walls": {
            "position": [axis(x0, inner, margin, 0.005), axis(y0, inner, margin, 0.005),
                         axis(z0, inner, margin, 0.005)],
            "orientation": [axis(0.0, 0.2, 0.1, 0.02)] * 3,
            "centre_abc": [0.0, 0.0, math.pi],
        },
        "payload": {"mass": 0.0, "com": [0.0, 0.0, 0.0]},
    }
    write_cell(tmp, cell, **safety)  # the walls and payload are the cell spec's
    p = tmp / "safety.yaml"
    p.write_text(yaml.safe_dump({"cell": "cell.yaml"}))
    return p


def start_supervised(tmp: Path, cell: str, endpoint: str) -> tuple[subprocess.Popen, subprocess.Popen, int]:
    """safety_walls (these walls) and robot_gw as processes on ``endpoint``; robot_gw's RSI port."""
    rsi_port = free_port(socket.SOCK_DGRAM)
    common = ["--cell", cell, "--connect", endpoint]
    sup = start("services.safety_walls", *common, "--config", str(write_configs(tmp, cell)))
    gw = start("services.robot_gw", *common, "--rsi-bind", f"127.0.0.1:{rsi_port}")
    return sup, gw, rsi_port


class RogueController:
    """Answers each RobotState with the step its current phase asks for; also plays the sensor."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.keys = keys
        self.phase = "rest"
        self.seq = 0
        self.nan_sent_at: float | None = None
        self.pub = session.declare_publisher(keys.command, express=True)
        self.wrench_pub = session.declare_publisher(keys.wrench, express=True)
        # playing sensor_gw: the supervisor holds while sensor_gw's token is absent
        self.sensor_token = session.liveliness().declare_token(keys.alive("sensor_gw"))
        self.sub = session.declare_subscriber(keys.robot_state, inline(self.on_state))
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.sensor, daemon=True)
        self.thread.start()

    def step_for(self, phase: str) -> tuple:
        if phase == "too_fast":
            return (0.005, 0.0, 0.0, 0.0, 0.0, 0.0)  # 1.25 m/s asked
        if phase == "into_wall":
            return (0.0009, 0.0, 0.0, 0.0, 0.0, 0.0)  # 225 mm/s, on and on toward +x
        if phase == "nan":
            return (math.nan, 0.0, 0.0, 0.0, 0.0, 0.0)
        if phase == "after_nan":
            return (-0.0005, 0.0, 0.0, 0.0, 0.0, 0.0)  # ordinary steps: must stay held (latched)
        return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def on_state(self, sample: zenoh.Sample) -> None:
        st = decode(sample.payload.to_bytes(), RobotState)
        phase = self.phase
        d = self.step_for(phase)
        if phase == "nan" and self.nan_sent_at is None:
            self.nan_sent_at = time.time()
        self.seq += 1
        self.pub.put(encode(MotionCommand(seq=self.seq, stamp_ns=time.time_ns(), ipoc=st.ipoc, delta=d,
                                          velocity=tuple(v / TS for v in d), epoch=1)))

    def sensor(self) -> None:
        n = 0
        while not self.stop.is_set():
            n += 1
            # a live sensor: its numbers move and its sample counter advances (else: frozen, held)
            fx = 20.0 + 0.05 * (-1) ** n
            self.wrench_pub.put(encode(Wrench(seq=n, stamp_ns=time.time_ns(), force=(fx, 0.0, 0.0),
                                              torque=(0.0, 0.0, 0.0), valid=True, recv_ns=time.time_ns(),
                                              ft_sequence=n)))
            time.sleep(0.002)

    def close(self) -> None:
        self.stop.set()
        self.thread.join()
        self.sub.undeclare()
        self.pub.undeclare()
        self.wrench_pub.undeclare()
        self.sensor_token.undeclare()


def test_too_fast_into_the_wall_and_nan_are_never_executed(
        tmp_path: Path, zenoh_hub: zenoh.Session, zenoh_endpoint: str, cell: str) -> None:
    keys = Keys(cell)
    sup, gw, rsi_port = start_supervised(tmp_path, cell, zenoh_endpoint)
    rogue = RogueController(zenoh_hub, keys)
    cycles: list[tuple[float, str, tuple]] = []
    prev = [list(START)]

    def on_cycle(k: KukaStandIn) -> None:
        rsol = list(k.rsol)
        corr = tuple(a - b for a, b in zip(rsol, prev[0], strict=True))
        prev[0] = rsol
        cycles.append((time.time(), rogue.phase, corr))

    kuka = KukaStandIn(KukaOptions(gateway=("127.0.0.1", rsi_port), start_pose=START, poscorr_mm=1000.0,
                                   poscorr_deg=90.0, lag_s=0.0, delay_cycles=0), on_cycle=on_cycle)
    try:
        deadline = time.time() + 20
        alive = set()
        while time.time() < deadline and not {"safety_walls", "robot_gw"} <= alive:
            alive = {str(r.ok.key_expr).rsplit("/", 1)[-1]
                     for r in zenoh_hub.liveliness().get(keys.alive_all, timeout=1) if r.ok}
            time.sleep(0.1)
        assert {"safety_walls", "robot_gw"} <= alive
        time.sleep(0.3)  # let the supervisor arm
        robot = threading.Thread(target=kuka.run, kwargs={"duration": 7.0})
        robot.start()
        schedule = [(0.5, "too_fast"), (1.2, "rest"), (1.5, "into_wall"), (4.5, "nan"), (4.7, "after_nan")]
        t0 = time.time()
        for at, phase in schedule:
            time.sleep(max(0.0, t0 + at - time.time()))
            rogue.phase = phase
        time.sleep(max(0.0, t0 + 6.0 - time.time()))
        reset = query_one(zenoh_hub, keys.safety_reset, b"test operator")
        robot.join()
    finally:
        rogue.close()
        rc_gw, _, err_gw = stop(gw)
        rc_sup, _, err_sup = stop(sup)
    assert rc_gw == 0 and rc_sup == 0, err_gw[-1500:] + err_sup[-1500:]
    rep = kuka.report
    assert not rep.timed_out and rep.cycles > 500, rep.text()  # it cycled (of 1750: a floor load meets)

    x = X0_MM
    moved = {"too_fast": 0, "into_wall": 0}
    fastest = 0.0
    x_max = X0_MM
    after_nan: list[tuple[float, float]] = []
    for t, phase, corr in cycles:
        assert all(math.isfinite(c) for c in corr)
        assert math.hypot(*corr[0:3]) <= CAP_MM + 1e-6, (phase, corr)  # the speed cap, every cycle
        x += corr[0]
        x_max = max(x_max, x)
        assert x <= X0_MM + INNER_MM + MARGIN_MM + 1e-6, (phase, x)  # never past the outer wall
        if phase in moved and corr[0] > 0:
            moved[phase] += 1
        if phase == "too_fast":
            fastest = max(fastest, corr[0])
        if rogue.nan_sent_at is not None and t > rogue.nan_sent_at + 3 * TS and t < t0 + 6.0:
            # latched from the NaN on, until the reset: braking along the ramp, then at rest
            after_nan.append((t, math.hypot(*corr[0:3])))
    steps = [n for _, n in after_nan]
    assert steps and all(b <= a + 1e-4 for a, b in itertools.pairwise(steps)), steps[:50]  # only slower
    rest_within = math.ceil(steps[0] / RAMP_MM) + 3  # v / a_max + 3 cycles
    assert all(n == 0.0 for n in steps[rest_within:]), steps[:rest_within + 5]
    assert moved["too_fast"] > 100 and moved["into_wall"] > 100  # the veto scaled, it did not just hold
    assert fastest == pytest.approx(CAP_MM, rel=1e-3)  # asked for 5 mm per cycle, got the cap
    assert x_max > X0_MM + INNER_MM  # it did get between the walls, and stopped there
    assert x < x_max  # after the reset, ordinary commands move it again (back toward the centre)
    assert reset is not None and decode(reset, Reply).ok
