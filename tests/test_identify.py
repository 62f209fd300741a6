"""The identification procedure (core.identify) in a pure closed loop: poses, ramps, settling, solve."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.frames import IDENTITY9, abc9, abc_of9, exp9, log9, mul9, mul9_t
from core.identify import (
    IdentifySettings,
    Phase,
    Procedure,
    fit_tilt,
    next_step,
    planned_condition,
    targets,
    tilts,
)
from core.payload import PayloadParams, wrench_of_payload
from core.walls import WallAxis, WallParams

TS = 0.004
START = (0.0, 0.0, math.pi)  # tool pointing down, as the simulated cell starts
TRUE = PayloadParams(mass=43.5, com=(0.01, -0.02, 0.15), force_offset=(2.0, -1.0, 3.0),
                     torque_offset=(0.2, -0.1, 0.05))
ROT_WALL = WallAxis(lo=-0.3, hi=0.3, margin=0.1, h=0.03)
POS_WALL = WallAxis(lo=-1.0, hi=1.0, margin=0.1, h=0.02)
WALLS = WallParams(position=(POS_WALL,) * 3, orientation=(ROT_WALL,) * 3, centre_abc=START)
FAST = IdentifySettings(rot_speed=0.3, rot_accel=1.0, settle_s=0.2, collect_s=0.3)


def run_loop(proc: Procedure, load: PayloadParams = TRUE, noise: float = 0.3, lag: int = 2,
             per_cycle: int = 4, seed: int = 1, push: float = 0.0, max_cycles: int = 200_000) -> dict:
    """A robot that executes every step ``lag`` cycles late and a sensor that reads the load."""
    rng = np.random.default_rng(seed)
    rot = abc9(*START)
    queue = [(0.0, 0.0, 0.0)] * lag
    steps: list[tuple[float, float, float]] = []
    coords = []
    while not proc.finished and proc.cycles < max_cycles:
        d = proc.step(abc_of9(rot))
        steps.append(d)
        queue.append(d)
        rot = mul9(exp9(*queue.pop(0)), rot)
        coords.append(log9(mul9_t(rot, abc9(*START))))
        rs = np.array(mul9(rot, IDENTITY9)).reshape(3, 3)
        f, t = wrench_of_payload(rs, load)
        for _ in range(per_cycle):
            n = rng.normal(0.0, noise, 3)
            proc.observe((f[0] + n[0] + push, f[1] + n[1], f[2] + n[2],
                          t[0] + n[0] / 10, t[1] + n[1] / 10, t[2] + n[2] / 10))
            push = -push  # a push that never settles when given: +push, -push, ...
    return {"steps": np.array(steps), "coords": np.array(coords)}


def test_tilts_walk_round_the_vertical() -> None:
    t = tilts(0.25)
    assert len(t) == 9 and t[0] == (0.0, 0.0, 0.0)
    assert all(math.isclose(math.hypot(x, y), 0.25) and z == 0.0 for x, y, z in t[1:])
    # neighbours are 45 degrees apart round the circle: short moves
    gaps = [math.dist(a, b) for a, b in itertools.pairwise(t[1:])]
    assert max(gaps) == pytest.approx(2 * 0.25 * math.sin(math.pi / 8))


def test_planned_condition_good_for_the_default_tilt_bad_for_a_tiny_one() -> None:
    g = (0.0, 0.0, -9.80665)
    assert planned_condition(targets(START, 0.25), IDENTITY9, g) < 15.0
    assert planned_condition(targets(START, 0.005), IDENTITY9, g) > 100.0
    assert planned_condition(targets(START, 0.0), IDENTITY9, g) > 1e12  # all the same pose


def test_fit_tilt_shrinks_into_the_walls() -> None:
    assert fit_tilt(START, 0.25, WALLS) == 0.25
    t = fit_tilt(START, 0.6, WALLS)
    assert 0.2 < t < 0.3 - 0.01
    narrow = WallParams(position=(POS_WALL,) * 3, orientation=(WallAxis(lo=-0.02, hi=0.02, margin=0.05,
                                                                          h=0.01),) * 3,
                        centre_abc=START)
    assert fit_tilt(START, 0.25, narrow) == 0.0


@settings(max_examples=300, deadline=None)
@given(st.floats(0.0, 2.0), st.floats(1e-6, 1e-3), st.floats(1e-4, 1e-2))
def test_next_step_ramps_and_ends_on_the_target(distance: float, lim: float, cap: float) -> None:
    """Every step within lim of the last (from and to rest), none above cap, the sum the distance."""
    step, remaining, total, n = 0.0, distance, 0.0, 0
    while True:
        s = next_step(step, remaining, lim, cap)
        assert s >= 0.0 and s <= cap + 1e-18
        assert abs(s - step) <= lim * (1 + 1e-9)
        if s == 0.0 and step == 0.0:
            break
        step, remaining, total, n = s, remaining - s, total + s, n + 1
        assert n < 10_000_000
    assert total == pytest.approx(distance, abs=1e-9)


def test_identifies_a_load_the_spec_does_not_know() -> None:
    proc = Procedure(FAST, TS, IDENTITY9, walls=WALLS)
    out = run_loop(proc)
    r = proc.result
    assert proc.phase is Phase.DONE and r is not None and r.ok, r
    assert r.poses == 9
    assert r.mass_kg == pytest.approx(43.5, rel=0.005)
    assert math.dist(r.com_m, TRUE.com) < 0.003
    assert r.force_offset_n == pytest.approx(TRUE.force_offset, abs=0.5)
    assert r.condition < 15.0
    steps = out["steps"]
    lim = FAST.rot_accel * TS * TS
    assert np.max(np.linalg.norm(np.diff(steps, axis=0, prepend=0.0), axis=1)) <= lim * (1 + 1e-9)
    assert np.max(np.linalg.norm(steps, axis=1)) <= FAST.rot_speed * TS * (1 + 1e-9)
    assert np.max(np.abs(out["coords"])) <= 0.3  # never past the inner orientation walls
    assert np.max(np.abs(out["coords"][-1])) < 1e-9  # back at the start


def test_refuses_a_badly_conditioned_set_without_moving() -> None:
    proc = Procedure(IdentifySettings(tilt=0.005), TS, IDENTITY9)
    out = run_loop(proc)
    assert proc.phase is Phase.REFUSED and proc.result is not None and not proc.result.ok
    assert "condition number" in proc.result.reason
    assert not np.any(out["steps"])


def test_a_force_that_never_settles_is_refused_at_rest() -> None:
    proc = Procedure(IdentifySettings(settle_timeout_s=1.0, settle_s=0.2), TS, IDENTITY9)
    out = run_loop(proc, push=5.0)  # +-5 N alternating: std 5 N, above the 1 N threshold
    assert proc.phase is Phase.REFUSED and "did not settle" in proc.result.reason  # type: ignore[union-attr]
    assert not np.any(out["steps"][-5:])


def test_a_robot_that_does_not_follow_is_refused_at_rest() -> None:
    proc = Procedure(FAST, TS, IDENTITY9)
    steps = []
    # the robot never moves (a supervisor that holds): every move ends short of its pose
    while not proc.finished and proc.cycles < 100_000:
        steps.append(proc.step(START))
        for _ in range(4):
            f, t = wrench_of_payload(np.array(abc9(*START)).reshape(3, 3), TRUE)
            proc.observe((*f, *t))
    r = proc.result
    assert proc.phase is Phase.REFUSED and r is not None and "after 3 moves" in r.reason, r
    assert r.poses == 1  # the start pose, which it was at
    s = np.array(steps)
    lim = FAST.rot_accel * TS * TS
    assert np.max(np.linalg.norm(np.diff(s, axis=0, prepend=0.0), axis=1)) <= lim * (1 + 1e-9)
    assert not np.any(s[-1])


def test_lost_steps_are_made_up_from_where_the_robot_stopped() -> None:
    """A robot that drops every 7th step (late replies) still reaches every pose, within REACH_RAD."""
    proc = Procedure(FAST, TS, IDENTITY9)
    rot = abc9(*START)
    reached = []
    while not proc.finished and proc.cycles < 200_000:
        d = proc.step(abc_of9(rot))
        if proc.cycles % 7:
            rot = mul9(exp9(*d), rot)
        rs = np.array(rot).reshape(3, 3)
        f, t = wrench_of_payload(rs, TRUE)
        for _ in range(4):
            proc.observe((*f, *t))
        if proc.phase is Phase.COLLECT:
            reached.append(log9(mul9_t(rot, proc.plan[proc.index])))
    assert proc.phase is Phase.DONE and proc.result is not None and proc.result.ok
    assert max(math.hypot(*v) for v in reached) <= 0.01
    assert proc.result.mass_kg == pytest.approx(43.5, rel=1e-6)
