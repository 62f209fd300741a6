"""The stand-ins' own load physics (sim/physics.py) against scipy's Rotation (the independent
reference) and the controller's (core.frames, core.payload).

The stand-in and core are written apart on purpose (issue 8): the cross-check at random poses,
mounts, centres of mass and gravity directions is what makes either trustworthy. A deliberately
wrong convention in the controller's path must show up against the stand-in as a wrench above
the deadband and, in a closed loop, as drift after the operator lets go; with the stand-in sharing
the controller's code (as it used to) the same error cancels out.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from common.cell import CellSpec
from common.config import SensorMount
from common.messages import RobotState, Wrench
from core.frames import abc_to_matrix, apply_increment, matrix_to_abc
from core.params import cell_preset
from core.payload import PayloadParams, external_wrench, wrench_of_payload
from core.walls import orientation_coordinates
from services.controller import pipeline
from services.controller.config import ControllerConfig
from services.controller.shell import core_params
from sim import cell, physics, profiles, settle

G = physics.STANDARD_GRAVITY_MPS2
KUKA = "ZYX"  # scipy: upper case is intrinsic, z then the new y then the new x: Rz(A) Ry(B) Rx(C)


def scipy_kuka(abc_: tuple) -> Rotation:
    """The reference: KUKA A B C as scipy has it."""
    return Rotation.from_euler(KUKA, [float(v) for v in abc_])
DEADBAND_N = cell_preset().axes[0].deadband  # 10 N
DEADBAND_NM = cell_preset().axes[3].deadband  # 5 N m

angle = st.floats(-math.pi, math.pi)
abc = st.tuples(angle, st.floats(-1.55, 1.55), angle)
any_abc = st.tuples(angle, st.floats(-math.pi / 2, math.pi / 2), angle)
com = st.tuples(*[st.floats(-0.5, 0.5)] * 3)
small = st.tuples(*[st.floats(-20.0, 20.0)] * 3)
push = st.tuples(*[st.floats(-100.0, 100.0)] * 3)
direction = st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(lambda v: math.hypot(*v) > 0.1)


def both(mass: float, c: tuple, f0: tuple = (0.0,) * 3, t0: tuple = (0.0,) * 3,
         g: tuple = (0.0, 0.0, -G)) -> tuple[physics.Load, PayloadParams]:
    """The same load as the stand-in and as the controller describe it."""
    return (physics.Load(mass=mass, com=c, force_offset=f0, torque_offset=t0, gravity=g),
            PayloadParams(mass=mass, com=c, force_offset=f0, torque_offset=t0, gravity=g))


# --- hand values of the stand-in alone --------------------------------------------------------

def test_tool_down_reads_the_weight_along_its_own_z_and_no_torque() -> None:
    load = physics.Load(mass=40.0, com=(0.0, 0.0, 0.12))
    r = physics.sensor_reading(np.radians((0.0, 0.0, 180.0)), load)  # tool z points down
    assert r == pytest.approx((0.0, 0.0, 40.0 * G, 0.0, 0.0, 0.0), abs=1e-9)


def test_tool_horizontal_reads_the_weight_moment_about_its_x() -> None:
    # C = -90 deg: sensor y points down (base -z), sensor z along base +y; the load 12 cm out
    # along sensor z hangs 12 cm out along base y: moment (0, 0.12, 0) x (0, 0, -m g) = -0.12 m g x
    load = physics.Load(mass=40.0, com=(0.0, 0.0, 0.12))
    r = physics.sensor_reading((0.0, 0.0, -math.pi / 2), load)
    assert r == pytest.approx((0.0, 40.0 * G, 0.0, -0.12 * 40.0 * G, 0.0, 0.0), abs=1e-9)


def test_kuka_angles_are_z_then_y_then_x_intrinsic() -> None:
    # A = 90 deg alone turns tool x onto base y; B = 90 deg alone turns tool x onto base -z
    x = np.array([1.0, 0.0, 0.0])
    assert physics.kuka_matrix((math.pi / 2, 0, 0)) @ x == pytest.approx((0, 1, 0), abs=1e-12)
    assert physics.kuka_matrix((0, math.pi / 2, 0)) @ x == pytest.approx((0, 0, -1), abs=1e-12)
    # A then B about the new y: tool x goes to base -z whatever A was
    assert physics.kuka_matrix((0.7, math.pi / 2, 0.0)) @ x == pytest.approx((0, 0, -1), abs=1e-12)


# --- the cross-check: the stand-in, scipy and core agree --------------------------------------

@settings(max_examples=300, deadline=None)
@given(abc)
def test_rotation_convention_agrees_with_scipy_and_core(pose: tuple) -> None:
    mine = physics.kuka_matrix(pose)
    assert np.abs(mine - scipy_kuka(pose).as_matrix()).max() < 1e-12
    assert np.abs(mine - abc_to_matrix(pose)).max() < 1e-12
    assert np.abs(physics.kuka_matrices(np.array([pose, pose]))[1] - mine).max() < 1e-15


@settings(max_examples=200, deadline=None)
@given(a=abc, b=abc, tiny=st.floats(0.0, 1e-6))
def test_relative_angles_agree_with_scipy_also_near_zero(a: tuple, b: tuple, tiny: float) -> None:
    ra, rb = physics.kuka_matrix(a), physics.kuka_matrix(b)
    want = (scipy_kuka(b) * scipy_kuka(a).inv()).magnitude()
    assert physics.relative_angles(ra, rb) == pytest.approx(want, abs=1e-9)
    near = physics.kuka_matrix((a[0] + tiny, a[1], a[2]))  # a turn of ``tiny`` about base z
    assert physics.relative_angles(ra, near) == pytest.approx(tiny, abs=1e-12)


@settings(max_examples=300, deadline=None)
@given(pose=abc, mount=abc, c=com, mass=st.floats(0.0, 100.0), f0=small, t0=small, gdir=direction)
def test_load_wrench_agrees_at_random_poses_mounts_and_centres_of_mass(
        pose: tuple, mount: tuple, c: tuple, mass: float, f0: tuple, t0: tuple, gdir: tuple) -> None:
    n = math.hypot(*gdir)
    g = tuple(G * v / n for v in gdir)  # floor, wall or ceiling mounted robot
    mine, theirs = both(mass, c, f0, t0, g)
    f, t = physics.load_wrench(physics.sensor_orientation(pose, mount), mine)
    f2, t2 = wrench_of_payload(abc_to_matrix(pose) @ abc_to_matrix(mount), theirs)
    assert np.abs(f - np.asarray(f2)).max() < 1e-9 * (1.0 + mass * G)
    assert np.abs(t - np.asarray(t2)).max() < 1e-9 * (1.0 + mass * G)


@settings(max_examples=200, deadline=None)
@given(pose=abc, mount=abc, c=com, mass=st.floats(1.0, 80.0), f_b=push, t_b=small)
def test_the_controller_recovers_the_operators_push_from_the_stand_ins_reading(
        pose: tuple, mount: tuple, c: tuple, mass: float, f_b: tuple, t_b: tuple) -> None:
    """The real controller path (config, mount, RobotState, Wrench) against the stand-in."""
    mine, theirs = both(mass, c, (1.5, -2.0, 0.5), (0.1, 0.2, -0.3))
    reading = physics.sensor_reading(pose, mine, mount, f_b, t_b)
    spec = CellSpec(payload=theirs, mount=SensorMount(abc=mount))
    core = pipeline.ControllerCore(core_params(ControllerConfig(cell=spec)))
    state = RobotState(seq=1, stamp_ns=0, ipoc=4, pose=(1.0, 0.0, 1.0, *pose))
    w = core.human_wrench(state, Wrench(seq=1, stamp_ns=0, force=reading[0:3], torque=reading[3:6],
                                        valid=True), 0)
    assert w is not None
    assert w == pytest.approx((*f_b, *t_b), abs=1e-9 * (1.0 + mass * G))


@settings(max_examples=200, deadline=None)
@given(start=abc, d=st.tuples(*[st.floats(-0.5, 0.5)] * 3))
def test_base_frame_increments_agree(start: tuple, d: tuple) -> None:
    want = Rotation.from_rotvec(d) * scipy_kuka(start)  # rotation about the base axes
    got = scipy_kuka(apply_increment(start, d))
    assert (got * want.inv()).magnitude() < 1e-9


@settings(max_examples=200, deadline=None)
@given(any_abc)
def test_matrix_to_abc_gives_back_the_rotation_even_at_the_lock(pose: tuple) -> None:
    r = scipy_kuka(pose)
    back = scipy_kuka(matrix_to_abc(r.as_matrix()))
    assert (back * r.inv()).magnitude() < 1e-9


@settings(max_examples=200, deadline=None)
@given(pose=abc, centre=abc)
def test_orientation_wall_coordinates_are_the_base_rotation_vector_from_the_centre(
        pose: tuple, centre: tuple) -> None:
    want = scipy_kuka(pose) * scipy_kuka(centre).inv()
    got = Rotation.from_rotvec(np.asarray(orientation_coordinates(pose, centre), dtype=float))
    assert (got * want.inv()).magnitude() < 1e-9


# --- a deliberately wrong convention is caught ---------------------------------------------------

def wrong_order(abc_: tuple) -> np.ndarray:
    """A classic slip: Rx(C) Ry(B) Rz(A), the product the wrong way round (extrinsic z, y, x)."""
    return Rotation.from_euler("zyx", list(abc_)).as_matrix()


def wrong_order9(a: float, b: float, c: float) -> tuple[float, ...]:
    """wrong_order as the nine floats the controller's per-cycle code uses (core.frames.abc9)."""
    return tuple(float(v) for v in wrong_order((a, b, c)).ravel())


def transposed(abc_: tuple) -> np.ndarray:
    """Another: the base-to-tool matrix where the tool-to-base one belongs."""
    return abc_to_matrix(abc_).T


TILTED_AND_TWISTED = np.radians((12.0, 0.0, 192.0))  # where the tilt scenario's first two moves end
SIM = PayloadParams(mass=cell.SIM_PAYLOAD.mass, com=cell.SIM_PAYLOAD.com)


@pytest.mark.parametrize("bug", [wrong_order, transposed])
def test_a_wrong_rotation_convention_leaves_a_wrench_above_the_deadband(bug) -> None:
    reading = physics.sensor_reading(TILTED_AND_TWISTED, cell.SIM_PAYLOAD)
    f, t = external_wrench(reading[0:3], reading[3:6], bug(TILTED_AND_TWISTED), SIM)
    assert math.hypot(*f) > DEADBAND_N or math.hypot(*t) > DEADBAND_NM, (f, t)
    # ... which a stand-in sharing the controller's (wrong) code would have hidden:
    f_same, t_same = wrench_of_payload(bug(TILTED_AND_TWISTED), SIM)
    f, t = external_wrench(f_same, t_same, bug(TILTED_AND_TWISTED), SIM)
    assert math.hypot(*f) < 1e-9 and math.hypot(*t) < 1e-9


def closed_loop(profile: profiles.AnyProfile, config: ControllerConfig,
                mount: tuple = cell.SIM_MOUNT_ABC) -> np.ndarray:
    """The controller's real core against the stand-in's physics and an ideal robot, in process:
    pose -> stand-in reading -> ControllerCore -> base-frame increment -> pose. The trace rows are
    settle.TRACE_COLUMNS."""
    core = pipeline.ControllerCore(core_params(config))
    ts = config.model.cycle_s
    pos = np.array(cell.START_POSE[0:3]) / 1000.0
    rot = scipy_kuka(np.radians(cell.START_POSE[3:6]))
    rows = []
    for k in range(round(profiles.duration(profile) / ts)):
        t = k * ts
        pose_abc = rot.as_euler(KUKA)
        w = profiles.wrench(profile, t)
        reading = physics.sensor_reading(pose_abc, cell.SIM_PAYLOAD, mount, w[0:3], w[3:6])
        rows.append((t, *pos, float(np.linalg.norm(w)), *pose_abc))
        state = RobotState(seq=k, stamp_ns=0, ipoc=4 * k, pose=(*pos, *pose_abc))
        out, _ = core.step(state, Wrench(seq=k, stamp_ns=0, force=reading[0:3], torque=reading[3:6],
                                         valid=True), 0)
        pos = pos + np.asarray(out.delta[0:3])
        rot = Rotation.from_rotvec(np.asarray(out.delta[3:6])) * rot
    return np.asarray(rows)


TILT = profiles.tilt_and_twist()
RIGHT = ControllerConfig(cell=CellSpec(payload=SIM))


def test_in_a_closed_loop_the_part_rests_where_it_was_released() -> None:
    tr = closed_loop(TILT, RIGHT)
    m = settle.release_drift(tr, TILT, RIGHT.model.cycle_s)
    # the scenario turns the part 10-30 deg about x (C from 180 deg), then about z (A)
    tilt = np.degrees(np.abs(np.remainder(tr[:, 7], 2 * math.pi) - math.pi))
    assert 10.0 <= tilt.max() <= 30.0 and 10.0 <= np.degrees(np.abs(tr[:, 5])).max() <= 30.0
    assert len(m["releases"]) == 3 and m["releases_not_at_rest"] == 0, m
    assert m["release_drift_mm"] < 0.01 and m["release_drift_deg"] < 0.2, m
    assert settle.drift_problems(m) == []


@pytest.mark.parametrize("fault", ["wrong rotation order", "centre of mass on the wrong side",
                                   "sensor turned 30 deg on its flange"])
def test_in_a_closed_loop_a_wrong_frame_shows_as_drift(fault: str, monkeypatch: pytest.MonkeyPatch) -> None:
    config, mount = RIGHT, cell.SIM_MOUNT_ABC
    if fault == "wrong rotation order":
        monkeypatch.setattr(pipeline, "abc9", wrong_order9)  # the controller's code is wrong
    elif fault == "centre of mass on the wrong side":
        wrong = PayloadParams(mass=SIM.mass, com=(0.0, 0.0, -SIM.com[2]))
        config = ControllerConfig(cell=CellSpec(payload=wrong))
    else:
        mount = (math.radians(30.0), 0.0, 0.0)  # turned on the flange: invisible while the tool points down
    m = settle.release_drift(closed_loop(TILT, config, mount), TILT, RIGHT.model.cycle_s)
    moved = [r["moved_mm"] for r in m["releases"]]
    turned = [r["moved_deg"] for r in m["releases"]]
    assert settle.drift_problems(m) or m["releases_not_at_rest"], m
    assert max(moved) > settle.DRIFT_PROBLEM_MM or max(turned) > settle.DRIFT_PROBLEM_DEG, m
