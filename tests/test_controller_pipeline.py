"""The controller's rule: compensated human push in, admittance motion out; no force, no push."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.cell import CellSpec
from common.messages import RobotState, Wrench
from core.frames import abc_to_matrix
from core.payload import PayloadParams, wrench_of_payload
from services.controller.config import ControllerConfig
from services.controller.pipeline import ControllerCore
from services.controller.shell import core_params

MS = 1_000_000
PAYLOAD = PayloadParams(mass=40.0, com=(0.9, 0.0, 0.1))


def reading(abc: tuple, human_base: tuple) -> Wrench:
    """What the sensor reads at orientation abc: the load's weight plus a human force (base frame)."""
    r = abc_to_matrix(abc)
    f_load, t_load = wrench_of_payload(r, PAYLOAD)
    f_h = r.T @ human_base  # the human's force in sensor axes, applied at the sensor origin
    force = tuple(float(a + b) for a, b in zip(f_load, f_h, strict=True))
    return Wrench(seq=1, stamp_ns=1, force=force, torque=tuple(float(t) for t in t_load), valid=True)


def state(abc: tuple = (0.0, 0.0, 0.0)) -> RobotState:
    return RobotState(seq=1, stamp_ns=1, ipoc=4, pose=(1.0, 0.0, 1.0, *abc))


@settings(max_examples=40, deadline=None)
@given(abc=st.tuples(*[st.floats(-1.2, 1.2)] * 3), push=st.floats(15.0, 60.0))
def test_only_the_human_push_moves_the_model(abc: tuple, push: float) -> None:
    core = ControllerCore(core_params(ControllerConfig(cell=CellSpec(payload=PAYLOAD))))
    w = reading(abc, (push, 0.0, 0.0))
    for _ in range(50):
        out, used = core.step(state(abc), w, 1 * MS)
    assert used
    assert out.v[0] > 0.0
    for j in range(1, 6):  # the 40 kg weight does not leak into any other axis
        assert math.isclose(out.v[j], 0.0, abs_tol=1e-9)


def test_load_alone_does_not_move_the_robot_at_any_pose() -> None:
    core = ControllerCore(core_params(ControllerConfig(cell=CellSpec(payload=PAYLOAD))))
    for abc in [(0.0, 0.0, 0.0), (0.5, -0.4, 1.0), (math.pi / 2, 0.3, -0.7)]:
        for _ in range(100):
            out, _ = core.step(state(abc), reading(abc, (0.0, 0.0, 0.0)), 1 * MS)
        assert all(abs(d) < 1e-12 for d in out.delta)


def test_stale_or_invalid_wrench_counts_as_no_force() -> None:
    core = ControllerCore(core_params(ControllerConfig(cell=CellSpec(payload=PAYLOAD))))
    push = reading((0.0, 0.0, 0.0), (40.0, 0.0, 0.0))
    for _ in range(100):
        core.step(state(), push, 1 * MS)
    v_moving = core.model.state.v[0]
    assert v_moving > 0
    bad = Wrench(seq=2, stamp_ns=1, force=push.force, torque=push.torque, valid=False)
    out, used = core.step(state(), bad, 1 * MS)
    assert not used and out.f[0] == 0.0
    out, used = core.step(state(), push, 500 * MS)  # half a second old
    assert not used
    out, used = core.step(state(), None, 0)
    assert not used
    assert 0.0 <= core.model.state.v[0] < v_moving  # decelerating, never reversed


def test_disabled_axes_get_no_force() -> None:
    cfg = ControllerConfig(cell=CellSpec(payload=PAYLOAD), axes_enabled=(False, True, True, True, True, True))
    core = ControllerCore(core_params(cfg))
    out, _ = core.step(state(), reading((0.0, 0.0, 0.0), (50.0, 0.0, 0.0)), 1 * MS)
    assert out.f[0] == 0.0 and out.v[0] == 0.0


def _drag(core: ControllerCore, cycles: int, executed=None, gain=(1.0,) * 6) -> RobotState:
    """Push along x for ``cycles``; robot_gw reports ``executed(own step)`` as what it commanded."""
    w = reading((0.0, 0.0, 0.0), (40.0, 0.0, 0.0))
    last, last_ipoc = (0.0,) * 6, 0
    for k in range(cycles):
        ipoc = 4 * (k + 1)
        s = RobotState(seq=k + 1, stamp_ns=1, ipoc=ipoc, pose=(1.0, 0.0, 1.0, 0.0, 0.0, 0.0),
                       last_step=last, last_step_ipoc=last_ipoc, last_wall_gain=gain)
        out, _ = core.step(s, w, 1 * MS)
        last = tuple(executed(out.delta)) if executed else tuple(out.delta)
        last_ipoc = ipoc
    return s


def test_the_model_follows_a_robot_held_at_the_wall_and_the_paper_preset_does_not() -> None:
    from core.params import paper_preset

    held = ControllerCore(core_params(ControllerConfig(cell=CellSpec(payload=PAYLOAD))))
    _drag(held, 200, executed=lambda d: (0.0,) * 6)  # pushing, but the robot does not move
    assert abs(held.model.state.v[0]) < 0.002  # no wind-up: the model restarts from rest each cycle
    assert held.followed > 100

    free = ControllerCore(core_params(ControllerConfig(cell=CellSpec(payload=PAYLOAD))))
    _drag(free, 200)
    assert free.model.state.v[0] > 0.03 and free.followed == 0  # executed as proposed: nothing to follow

    cfg = ControllerConfig(cell=CellSpec(payload=PAYLOAD), model=paper_preset("proposed"))
    open_loop = ControllerCore(core_params(cfg))
    _drag(open_loop, 200, executed=lambda d: (0.0,) * 6)
    assert open_loop.model.state.v[0] > 0.03 and open_loop.followed == 0  # the paper's open scheme


def test_the_walls_attenuation_is_not_followed_but_a_cap_under_it_is() -> None:
    walled = ControllerCore(core_params(ControllerConfig(cell=CellSpec(payload=PAYLOAD))))
    gain = (0.3, 1.0, 1.0, 1.0, 1.0, 1.0)
    _drag(walled, 200, executed=lambda d: (d[0] * 0.3, *d[1:]), gain=gain)  # eq. 12 only
    assert walled.followed == 0 and walled.model.state.v[0] > 0.03
    capped = ControllerCore(core_params(ControllerConfig(cell=CellSpec(payload=PAYLOAD))))
    _drag(capped, 200, executed=lambda d: (min(d[0], 1e-5) * 0.3, *d[1:]), gain=gain)  # and a cap
    assert capped.followed > 0 and capped.model.state.v[0] < 0.005  # 2.5 mm/s plus one cycle


def test_once_the_push_stops_the_model_takes_the_robots_speed_in_the_band() -> None:
    """No wind-up at the wall: released (or pulled) in the band, the model's outward speed is the robot's."""
    core = ControllerCore(core_params(ControllerConfig(cell=CellSpec(payload=PAYLOAD))))
    gain = (0.1, 1.0, 1.0, 1.0, 1.0, 1.0)
    s = _drag(core, 200, executed=lambda d: (d[0] * 0.1, *d[1:]), gain=gain)
    v_free = core.model.state.v[0]
    assert v_free > 0.03  # pushing: the model kept its own speed
    step_exec = v_free * 0.004 * 0.1
    pull = reading((0.0, 0.0, 0.0), (-30.0, 0.0, 0.0))
    s = RobotState(seq=s.seq + 1, stamp_ns=1, ipoc=s.ipoc + 4, pose=s.pose,
                   last_step=(step_exec, 0, 0, 0, 0, 0), last_step_ipoc=s.ipoc, last_wall_gain=gain)
    out, _ = core.step(s, pull, 1 * MS)
    assert out.v[0] < 0.1 * v_free  # the pull starts from the robot's creep, not from the model's speed


def test_a_horizon_step_executed_a_cycle_late_is_not_a_change_to_follow() -> None:
    """A one-cycle pipeline: the robot executes each step one cycle after the model made it."""
    core = ControllerCore(core_params(ControllerConfig(cell=CellSpec(payload=PAYLOAD))))
    w = reading((0.0, 0.0, 0.0), (40.0, 0.0, 0.0))
    steps: dict[int, tuple] = {}
    for k in range(200):
        ipoc = 4 * (k + 1)
        src = ipoc - 8  # the step robot_gw commanded at ipoc - 4 came from the approval of ipoc - 8
        s = RobotState(seq=k + 1, stamp_ns=1, ipoc=ipoc, pose=(1.0, 0.0, 1.0, 0.0, 0.0, 0.0),
                       last_step=steps.get(src, (0.0,) * 6), last_step_ipoc=ipoc - 4 if k else 0,
                       last_step_source=src if src in steps else 0)
        out, _ = core.step(s, w, 1 * MS)
        steps[ipoc] = tuple(out.delta)
    free = ControllerCore(core_params(ControllerConfig(cell=CellSpec(payload=PAYLOAD))))
    _drag(free, 200)
    # not held back: only the very first cycles, where the robot really had not moved yet, are followed
    assert core.followed <= 2 * 6
    assert core.model.state.v[0] == pytest.approx(free.model.state.v[0], rel=0.01)
