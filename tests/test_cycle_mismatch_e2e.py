"""robot_gw and safety_walls against a robot at another cycle than the cell spec's: they hold, over
real UDP and Zenoh.

The cell spec says 4 ms (IPOC +4); the KUKA stand-in runs at 12 ms (#IPO, IPOC +12), as a robot
whose RSI object was set up for another cycle would. A supervisor stand-in approves a step for every
state. robot_gw must send no motion at all, say so once (stderr and its health's last error, with
the expected and the observed cycle), and count the held cycles. The same cell at 4 ms moves: the
hold comes from the cycle check, not from the test's set-up.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import zenoh

from common.bus import query_one
from common.messages import ApprovedCommand, Health, Keys, MotionCommand, RobotState, Wrench, decode, encode
from tests import procs
from tests.cellspec import METRE_WALLS, NO_PAYLOAD, service_config
from tests.test_robot_gw_e2e import FakeSupervisor, Gateway, assert_cycle_ran, run_robot_with, wait_token

DURATION_S = 3.0
STEP = (1e-5, 0.0, 0.0, 0.0, 0.0, 0.0)  # 0.01 mm per cycle along x: within every cap and the ramp


FOUR_MS = {"cycle_s": 0.004, "ipoc_per_cycle": 4}  # the spec's cycle: #IPO_FAST on a ms clock


@pytest.mark.slow
@pytest.mark.parametrize("robot_cycle_ms", [12, 4])
def test_robot_gw_holds_when_the_robot_runs_at_another_cycle_than_the_spec(
        robot_cycle_ms: int, cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session,
        tmp_path: Path) -> None:
    conf = service_config(tmp_path / "conf", "robot_gw", cell, cycle=FOUR_MS)
    gw = Gateway(cell, zenoh_endpoint, zenoh_hub, "--config", str(conf))
    try:
        sup = FakeSupervisor(zenoh_hub, cell, "answer")
        rc, rep, out = run_robot_with(sup, gw.port, tmp_path, DURATION_S, "--cycle-ms", str(robot_cycle_ms))
        h = gw.health(zenoh_hub, cell)
    finally:
        code, _stdout, err = gw.stop()
    out += f"\nrobot_gw counters {h.counters}\nrobot_gw stderr {err[-2000:]}"
    assert code == 0, out
    assert rc == 0 and not rep["timed_out"], out
    assert sup.sent > 0, out  # approvals were offered all along
    c = h.counters
    if robot_cycle_ms == 12:
        assert rep["nonzero_corrections"] == 0, out  # no motion reached the robot, not one cycle
        assert c["cycles_applied"] == 0 and c["cycles_continued"] == 0, out
        assert c["cycle_check"] == 2 and c["cycle_held"] == c["packets"] > 0, out
        assert not h.ok, out
        for text in (h.last_error, err):
            assert "expected IPOC +4 every 4 ms" in text and "observed IPOC +12" in text, out
        assert err.count("does not match the cell spec") == 1, out  # one clear error, not one per cycle
        assert '"event": "cycle_mismatch"' in err, out  # as a structured log line (also on log/robot_gw)
    else:
        assert_cycle_ran(rc, rep, out, DURATION_S)
        assert c["cycle_check"] == 1, out
        assert rep["nonzero_corrections"] > 0, out
        assert "does not match the cell spec" not in err, out


@pytest.mark.slow
@pytest.mark.parametrize("robot_cycle_ms", [12, 4])
def test_safety_walls_vetoes_every_command_when_the_robot_states_run_at_another_cycle(
        robot_cycle_ms: int, cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session,
        tmp_path: Path) -> None:
    """The states, wrenches and commands played from here at the robot's pace (IPOC +cycle ms): the
    supervisor approves at the spec's 4 ms and vetoes everything at 12 ms, saying why once."""
    keys = Keys(cell)
    conf = service_config(tmp_path / "conf", "safety_walls", cell, {"arm_after_beats": 1},
                          cycle=FOUR_MS, walls=METRE_WALLS, payload=NO_PAYLOAD)
    proc = procs.start("services.safety_walls", "--cell", cell, "--connect", zenoh_endpoint,
                       "--config", str(conf))
    approvals: list[ApprovedCommand] = []
    sensor = zenoh_hub.liveliness().declare_token(keys.alive("sensor_gw"))  # a live sensor_gw
    sub = zenoh_hub.declare_subscriber(keys.approved, lambda s: approvals.append(
        decode(s.payload.to_bytes(), ApprovedCommand)))
    pubs = [zenoh_hub.declare_publisher(k, express=True)
            for k in (keys.wrench, keys.robot_state, keys.command)]
    try:
        wait_token(zenoh_hub, keys.alive("safety_walls"))
        time.sleep(0.5)  # armed, and its subscriptions reached the hub
        period = robot_cycle_ms / 1000.0
        t0, ipoc = time.monotonic(), 1_000_000
        for k in range(int(1.5 / period)):
            delay = t0 + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            ipoc += robot_cycle_ms  # a KUKA's IPOC counts ms
            now = time.time_ns()
            noise = 0.05 * (-1) ** k  # a live sensor: its numbers move and its sample counter advances
            pubs[0].put(encode(Wrench(seq=k + 1, stamp_ns=now, force=(noise, 0.0, 0.0),
                                      torque=(0.0, 0.0, 0.0), valid=True, recv_ns=now, ft_sequence=k + 1)))
            pubs[1].put(encode(RobotState(seq=k + 1, stamp_ns=now, ipoc=ipoc, pose=(0.0,) * 6, recv_ns=now)))
            pubs[2].put(encode(MotionCommand(seq=k + 1, stamp_ns=now, ipoc=ipoc, delta=STEP,
                                             velocity=(0.0,) * 6, state_recv_ns=now)))
        time.sleep(0.3)
        data = query_one(zenoh_hub, keys.health("safety_walls"), timeout=3.0)
        assert data is not None, "safety_walls did not answer its health query"
        h = decode(data, Health)
    finally:
        for e in (sub, *pubs, sensor):
            e.undeclare()
        code, _out, err = procs.stop(proc)
    approved = [a for a in approvals if a.command_seq != 0]
    out = f"counters {h.counters}\nlast_error {h.last_error}\nstderr {err[-2000:]}"
    assert code == 0 and approvals, out  # it answered the commands
    if robot_cycle_ms == 12:
        assert approved == [] and all(a.delta == (0.0,) * 6 for a in approvals), out
        assert h.counters["cycle_check"] == 2 and not h.ok, out
        assert h.counters.get("veto: robot cycle is not the cell spec's", 0) > 0, out
        assert "expected IPOC +4 every 4 ms" in h.last_error and "observed IPOC +12" in h.last_error, out
        assert err.count("does not match the cell spec") == 1, out
    else:
        assert h.counters["cycle_check"] == 1 and approved, out
        assert "does not match the cell spec" not in err, out
