"""Payload compensation and identification: hand values, recovery at random poses, refusals."""

import math

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.config import ConfigError, from_mapping
from core.frames import abc9, abc_to_matrix, mul9, rotvec_to_matrix
from core.payload import (
    STANDARD_GRAVITY,
    PayloadParams,
    external_wrench,
    identify,
    offsets_after_tare,
    wrench_of_payload,
)

G = STANDARD_GRAVITY
LOAD = PayloadParams(mass=40.0, com=(0.9, 0.0, 0.0))
AIRFOIL = PayloadParams(
    mass=40.0, com=(0.9, 0.05, 0.12), force_offset=(3.0, -2.0, 5.0), torque_offset=(0.4, -0.3, 0.2)
)
RY90 = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])

angles = st.floats(-math.pi, math.pi)
poses = st.builds(lambda a, b, c: abc_to_matrix((a, b, c)), angles, st.floats(-1.5, 1.5), angles)
vec = st.tuples(*[st.floats(-200.0, 200.0)] * 3)


def test_hand_values_sensor_aligned_with_base() -> None:
    f, t = wrench_of_payload(np.eye(3), LOAD)
    # weight straight down; lever +0.9 m along x: torque (+x) x (-z) = +y, 0.9 m * 392.266 N
    assert f == pytest.approx((0.0, 0.0, -40.0 * G), abs=1e-12)
    assert t == pytest.approx((0.0, 0.9 * 40.0 * G, 0.0), abs=1e-12)
    assert t[1] == pytest.approx(353.039_4, abs=1e-4)


def test_hand_values_sensor_pitched_90_deg() -> None:
    # Ry(90): gravity reads +x in the sensor frame, along the com: no torque
    f, t = wrench_of_payload(RY90, LOAD)
    assert f == pytest.approx((40.0 * G, 0.0, 0.0), abs=1e-12)
    assert t == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_hand_value_human_push() -> None:
    # The human pushes 10 N along base +x on the load, 0.5 m out along sensor +x: torque (0, 0, 0)
    # about the sensor origin from that push is r x f = (0.5, 0, 0) x (10, 0, 0) = 0; add 2 N m yaw.
    f_load, t_load = wrench_of_payload(np.eye(3), AIRFOIL)
    f, t = external_wrench(
        (f_load[0] + 10.0, f_load[1], f_load[2]), (t_load[0], t_load[1], t_load[2] + 2.0), np.eye(3), AIRFOIL
    )
    assert f == pytest.approx((10.0, 0.0, 0.0), abs=1e-12)
    assert t == pytest.approx((0.0, 0.0, 2.0), abs=1e-12)


def test_result_is_in_base_axes() -> None:
    # sensor pitched 90 deg: its z axis is base +x (third column of R), so a push along base +x
    # reads along sensor +z
    f_load, t_load = wrench_of_payload(RY90, LOAD)
    f, _ = external_wrench((f_load[0], f_load[1], f_load[2] + 10.0), t_load, RY90, LOAD)
    assert f == pytest.approx((10.0, 0.0, 0.0), abs=1e-12)


@given(poses, vec, st.tuples(*[st.floats(-30.0, 30.0)] * 3))
def test_compensation_recovers_the_human_wrench(r: np.ndarray, f_h: tuple, t_h: tuple) -> None:
    f_load, t_load = wrench_of_payload(r, AIRFOIL)
    f_h_s, t_h_s = r.T @ np.array(f_h), r.T @ np.array(t_h)  # what the human adds, sensor frame
    f, t = external_wrench(tuple(f_load + f_h_s), tuple(t_load + t_h_s), r, AIRFOIL)
    np.testing.assert_allclose(f, f_h, atol=1e-9)
    np.testing.assert_allclose(t, t_h, atol=1e-9)


@given(poses, st.tuples(*[st.floats(-1.0, 1.0)] * 3))
def test_load_alone_compensates_to_zero_for_any_gravity(r: np.ndarray, gdir: tuple) -> None:
    n = math.sqrt(sum(x * x for x in gdir))
    g = tuple(G * x / n for x in gdir) if n > 1e-3 else (0.0, 0.0, -G)  # wall or ceiling mounted
    p = msgspec.structs.replace(AIRFOIL, gravity=g)
    f, t = external_wrench(*wrench_of_payload(r, p), r, p)
    assert max(map(abs, f + t)) < 1e-9


@given(poses, poses)
def test_offsets_after_tare(r_tare: np.ndarray, r: np.ndarray) -> None:
    raw = lambda rot: wrench_of_payload(rot, AIRFOIL)  # noqa: E731
    tared = tuple(np.subtract(a, b) for a, b in zip(raw(r), raw(r_tare), strict=True))
    f, t = external_wrench(tared[0], tared[1], r, offsets_after_tare(AIRFOIL, r_tare))
    assert max(map(abs, (*f, *t))) < 1e-9


def test_nested_lists_are_accepted_as_rotations() -> None:
    assert external_wrench((1.0, 2.0, 3.0), (0.0, 0.0, 0.0), RY90.tolist(), LOAD) == external_wrench(
        (1.0, 2.0, 3.0), (0.0, 0.0, 0.0), RY90, LOAD
    )


# ---- identification ----------------------------------------------------------------------------


def noisy_samples(p: PayloadParams, rots: list, rng: np.random.Generator, sf: float, st_: float) -> list:
    out = []
    for r in rots:
        f, t = wrench_of_payload(r, p)
        out.append((tuple(f + rng.normal(0.0, sf, 3)), tuple(t + rng.normal(0.0, st_, 3)), r))
    return out


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def test_identify_exact_samples_exactly() -> None:
    rng = np.random.default_rng(7)
    res = identify(noisy_samples(AIRFOIL, [random_rotation(rng) for _ in range(6)], rng, 0.0, 0.0))
    p = res.payload
    assert p.mass == pytest.approx(40.0, rel=1e-12)
    np.testing.assert_allclose(p.com, AIRFOIL.com, atol=1e-12)
    np.testing.assert_allclose(p.force_offset, AIRFOIL.force_offset, atol=1e-9)
    np.testing.assert_allclose(p.torque_offset, AIRFOIL.torque_offset, atol=1e-9)
    assert res.force_rms < 1e-9 and res.torque_rms < 1e-9 and res.samples == 6


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.floats(20.0, 60.0),
    st.tuples(st.floats(0.6, 1.0), st.floats(-0.1, 0.1), st.floats(-0.2, 0.2)),
    st.tuples(*[st.floats(-20.0, 20.0)] * 3),
    st.tuples(*[st.floats(-2.0, 2.0)] * 3),
)
def test_identify_recovers_a_heavy_payload_from_noisy_samples(
    seed: int, mass: float, com: tuple, f0: tuple, t0: tuple
) -> None:
    """8 random poses, sigma 0.5 N and 0.05 N m: mass within 0.15 kg, com within 3 mm, force
    offsets within 1.2 N, torque offsets within 0.25 N m. Over 3000 seeds the worst errors were
    0.07 kg, 1.6 mm, 0.76 N and 0.16 N m, so the bounds leave 1.5-2x headroom."""
    rng = np.random.default_rng(seed)
    truth = PayloadParams(mass=mass, com=com, force_offset=f0, torque_offset=t0)
    res = identify(noisy_samples(truth, [random_rotation(rng) for _ in range(8)], rng, 0.5, 0.05))
    p = res.payload
    assert abs(p.mass - mass) < 0.15
    assert np.max(np.abs(np.subtract(p.com, com))) < 3e-3
    assert np.max(np.abs(np.subtract(p.force_offset, f0))) < 1.2
    assert np.max(np.abs(np.subtract(p.torque_offset, t0))) < 0.25
    assert 0.1 < res.force_rms < 1.0 and 0.01 < res.torque_rms < 0.1  # the noise shows in the residual
    # what matters in the loop: the compensated wrench at a new pose is close to zero
    r = random_rotation(rng)
    f, t = external_wrench(*wrench_of_payload(r, truth), r, p)
    assert max(map(abs, f)) < 1.5 and max(map(abs, t)) < 0.5


DOWN = rotvec_to_matrix((math.pi, 0.0, 0.0))  # flange pointing down


def tilts(deg: list[tuple[float, float]]) -> list[np.ndarray]:
    return [rotvec_to_matrix((math.radians(a), math.radians(b), 0.0)) @ DOWN for a, b in deg]


def test_identify_from_realistic_tilts() -> None:
    rng = np.random.default_rng(3)
    rots = tilts([(0, 0), (30, 0), (-30, 0), (0, 30), (0, -30), (20, 20), (-20, -20), (20, -20)])
    res = identify(noisy_samples(AIRFOIL, rots, rng, 0.5, 0.05))
    assert res.condition < 10
    assert abs(res.payload.mass - 40.0) < 0.3
    assert np.max(np.abs(np.subtract(res.payload.com, AIRFOIL.com))) < 5e-3


@pytest.mark.parametrize(
    ("rots", "why"),
    [
        (tilts([(0, 0), (30, 0)]), "too few"),
        (tilts([(0, 0)] * 8), "one pose repeated"),
        ([rotvec_to_matrix((0, 0, math.radians(a))) @ DOWN for a in range(0, 360, 45)], "yaw only"),
        (tilts([(0, 0), (3, 0), (-3, 0), (0, 3), (0, -3), (2, 2)]), "tilts of 3 deg"),
        (tilts([(0, 0), (20, 0), (-20, 0), (10, 0), (-10, 0)]), "one axis, +-20 deg"),
    ],
)
def test_ill_conditioned_poses_are_refused(rots: list, why: str) -> None:
    samples = noisy_samples(AIRFOIL, rots, np.random.default_rng(0), 0.0, 0.0)
    with pytest.raises(ValueError, match="at least 3 static poses") as err:
        identify(samples)
    assert "two different horizontal axes" in str(err.value), why


def test_sign_error_is_refused() -> None:
    rng = np.random.default_rng(1)
    samples = [(tuple(-np.array(f)), t, r) for f, t, r in noisy_samples(AIRFOIL, tilts(
        [(0, 0), (30, 0), (-30, 0), (0, 30), (0, -30), (20, 20)]), rng, 0.0, 0.0)]  # fmt: skip
    with pytest.raises(ValueError, match="not positive"):
        identify(samples)


def test_non_rotation_is_refused() -> None:
    samples = noisy_samples(AIRFOIL, tilts([(0, 0), (30, 0), (0, 30)]), np.random.default_rng(0), 0.0, 0.0)
    samples[1] = (samples[1][0], samples[1][1], 2.0 * samples[1][2])
    with pytest.raises(ValueError, match="sample 1: the matrix is not a rotation"):
        identify(samples)


def test_config_requires_mass_and_com() -> None:
    with pytest.raises(ConfigError, match="mass"):
        from_mapping({"com": [0.9, 0.0, 0.0]}, PayloadParams, "payload.yaml")
    with pytest.raises(ConfigError, match=r"\$.mass"):
        from_mapping({"mass": -1.0, "com": [0.9, 0.0, 0.0]}, PayloadParams, "payload.yaml")
    p = from_mapping({"mass": 40.0, "com": [0.9, 0.0, 0.0]}, PayloadParams)
    assert p.gravity == (0.0, 0.0, -G)


@given(angles, st.floats(-1.5, 1.5), angles, angles, st.floats(-1.5, 1.5), angles, vec, vec)
def test_nine_floats_are_the_same_rotation_as_numpy(a: float, b: float, c: float, ma: float, mb: float,
                                                    mc: float, f: tuple, t: tuple) -> None:
    """The per-cycle callers pass mul9(abc9(pose), abc9(mount)) where abc_to_matrix(pose) @ mount was."""
    r_np = abc_to_matrix((a, b, c)) @ abc_to_matrix((ma, mb, mc))
    r9 = mul9(abc9(a, b, c), abc9(ma, mb, mc))
    for got, want in zip(wrench_of_payload(r9, AIRFOIL), wrench_of_payload(r_np, AIRFOIL), strict=True):
        assert got == pytest.approx(want, abs=1e-9)
    human9, human_np = external_wrench(f, t, r9, AIRFOIL), external_wrench(f, t, r_np, AIRFOIL)
    for got, want in zip(human9, human_np, strict=True):
        assert got == pytest.approx(want, abs=1e-9)
