"""`hrc param set safety_walls` against the real supervisor, robot_gw and the KUKA stand-in (real
processes, Zenoh, UDP), the test playing the controller and the sensor as in test_veto_e2e.

It attacks the rule's assumptions: a change while the robot sways is refused (moving); at rest a
narrower wall is accepted, and the robot driven into it then stops at the *new* outer wall, not the
old one; at rest again, a wall that would leave the robot outside is refused, and so is a value out
of the cell spec's bounds; once the robot stops sending states, a change is refused (stale: not
known to be at rest). Exactly the accepted changes are published as ParamChange records.
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import msgspec
import pytest
import zenoh

from common.messages import Keys, ParamChange, decode
from sim.kuka import KukaOptions, KukaStandIn
from tests.procs import run, stop
from tests.test_veto_e2e import INNER_MM, MARGIN_MM, START, X0_MM, RogueController, start_supervised

pytestmark = pytest.mark.slow

NEW_INNER_MM = 100.0  # the narrower wall the operator sets at rest: +100 mm instead of +300 mm
SWAY_MPS = 0.05


class Controller(RogueController):
    """The veto test's controller, with a phase that keeps the robot moving: +-50 mm/s, 1 s each way."""

    def step_for(self, phase: str) -> tuple:
        if phase == "sway":
            sign = 1.0 if int(time.monotonic()) % 2 else -1.0
            return (sign * SWAY_MPS * 0.004, 0.0, 0.0, 0.0, 0.0, 0.0)
        return super().step_for(phase)


def param(endpoint: str, cell: str, *args: str) -> tuple[int, str]:
    """``hrc param ARGS safety_walls ...`` as a user runs it: (exit code, stdout + stderr)."""
    verb, *rest = args
    res = run("hrc.tools.param", verb, "--connect", endpoint, "--cell", cell, "safety_walls", *rest,
              timeout=120)
    return res.returncode, res.stdout + res.stderr


def param_at_rest(endpoint: str, cell: str, *args: str) -> tuple[int, str]:
    """The same, asked again while the refusal is a late robot state (the rest watch is right to refuse
    then, and a loaded 2-core machine delays the stand-in's states past 12 ms now and then)."""
    for _ in range(10):
        rc, text = param(endpoint, cell, *args)
        if not any(w in text for w in ("stale", "old (more than", "stalled heartbeat")):
            break
        time.sleep(0.6)
    return rc, text


def test_limits_and_walls_change_only_at_rest_and_with_the_robot_inside(
        tmp_path: Path, zenoh_hub: zenoh.Session, zenoh_endpoint: str, cell: str) -> None:
    keys = Keys(cell)
    sup, gw, rsi_port = start_supervised(tmp_path, cell, zenoh_endpoint)
    ctl = Controller(zenoh_hub, keys)
    records: list[ParamChange] = []
    rec_sub = zenoh_hub.declare_subscriber(
        keys.param_change_all, lambda s: records.append(decode(s.payload.to_bytes(), ParamChange)))
    xs: list[tuple[str, float]] = []
    prev = [list(START)]
    x = [X0_MM]

    def on_cycle(k: KukaStandIn) -> None:
        rsol = list(k.rsol)
        x[0] += rsol[0] - prev[0][0]
        prev[0] = rsol
        xs.append((ctl.phase, x[0]))

    kuka = KukaStandIn(KukaOptions(gateway=("127.0.0.1", rsi_port), start_pose=START, poscorr_mm=1000.0,
                                   poscorr_deg=90.0, lag_s=0.0, delay_cycles=0), on_cycle=on_cycle)
    out: dict[str, tuple[int, str]] = {}
    try:
        deadline = time.time() + 30
        alive: set[str] = set()
        while time.time() < deadline and not {"safety_walls", "robot_gw"} <= alive:
            alive = {str(r.ok.key_expr).rsplit("/", 1)[-1]
                     for r in zenoh_hub.liveliness().get(keys.alive_all, timeout=1) if r.ok}
            time.sleep(0.1)
        assert {"safety_walls", "robot_gw"} <= alive
        out["before_any_state"] = param(zenoh_endpoint, cell, "set", "limits.speed", "0.2")
        robot = threading.Thread(target=kuka.run, kwargs={"duration": 120.0})
        robot.start()
        new_hi = (X0_MM + NEW_INNER_MM) / 1000.0
        time.sleep(1.5)  # still: more than the rest window of states
        out["at_rest"] = param_at_rest(zenoh_endpoint, cell, "set", "walls.x.hi", repr(new_hi))
        ctl.phase = "sway"
        time.sleep(0.5)
        out["moving"] = param(zenoh_endpoint, cell, "set", "walls.x.lo", repr((X0_MM - 200.0) / 1000.0))
        ctl.phase = "into_wall"
        time.sleep(3.0)  # 225 mm/s asked: far past the new outer wall, were it not enforced
        ctl.phase = "rest"
        time.sleep(1.5)
        x_rest = x[0]
        narrow = repr((X0_MM + 50.0) / 1000.0)
        out["outside"] = param_at_rest(zenoh_endpoint, cell, "set", "walls.x.hi", narrow)
        out["bounds"] = param(zenoh_endpoint, cell, "set", "limits.speed", "5")
        out["get"] = param(zenoh_endpoint, cell, "get", "walls.x.hi")
        kuka.stop()  # the robot leaves RSI: no more states
        robot.join(10)
        time.sleep(0.5)
        out["stale"] = param(zenoh_endpoint, cell, "set", "limits.speed", "0.2")
        reply = list(zenoh_hub.get(keys.safety_param_set, payload=b"\xff not json", timeout=5))
        time.sleep(0.3)
    finally:
        kuka.stop()
        rec_sub.undeclare()
        ctl.close()
        rc_gw, _, err_gw = stop(gw)
        rc_sup, _, err_sup = stop(sup)
    why = "\n".join(f"{k}: {v}" for k, v in out.items()) + err_sup[-2000:]
    assert rc_gw == 0 and rc_sup == 0, err_gw[-1500:] + err_sup[-1500:]
    assert out["before_any_state"][0] == 2 and "no robot state" in out["before_any_state"][1], why
    assert out["at_rest"][0] == 0 and "at rest, at once" in out["at_rest"][1], why
    assert out["moving"][0] == 2 and "moving" in out["moving"][1], why
    assert out["outside"][0] == 2 and "outside the new inner walls" in out["outside"][1], why
    assert out["bounds"][0] == 2 and "$.limits.speed" in out["bounds"][1], why
    assert out["get"][0] == 0 and float(out["get"][1].split()[0]) == new_hi, why
    assert out["stale"][0] == 2 and "not known to be at rest" in out["stale"][1], why
    assert len(reply) == 1 and reply[0].ok is not None
    assert msgspec.json.decode(reply[0].ok.payload.to_bytes())["ok"] is False  # a malformed request
    # the new wall is the one enforced: the robot got between the new walls and stopped at the new
    # outer wall, far inside the old inner one
    pushed = [v for phase, v in xs if phase == "into_wall"]
    assert pushed and max(v for _, v in xs) <= X0_MM + NEW_INNER_MM + MARGIN_MM + 1e-6, max(pushed)
    assert max(pushed) > X0_MM + NEW_INNER_MM and X0_MM + NEW_INNER_MM + MARGIN_MM < X0_MM + INNER_MM
    assert x_rest > X0_MM + NEW_INNER_MM  # where "outside" was judged: beyond the asked x.hi of +50 mm
    # exactly the accepted change was published, naming the supervisor and the identity
    assert [(r.service, r.name, r.new, r.by) for r in records] == [
        ("safety_walls", "walls.x.hi", new_hi, "operator")], records
    assert math.isclose(records[0].old, (X0_MM + INNER_MM) / 1000.0)
