"""Every sample checked: the force limits over a whole batch, and a frozen sensor told from a live one."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.messages import ForceSample
from core.sensorcheck import ForceLimits, Liveness, first_over_limit

PERIOD_NS = 1_000_000  # a 1 kHz sensor
LIMITS = ForceLimits(force=250.0, torque=80.0, raw_force=900.0)
LOAD_F = (0.0, 0.0, -392.4)  # 40 kg hanging below the sensor
LOAD_T = (0.0, 0.0, 0.0)


def sample(k: int, f: tuple[float, float, float], t=(0.0, 0.0, 0.0), valid: bool = True,
           ft: int | None = None) -> ForceSample:
    return ForceSample(ft if ft is not None else 10 * k, k, f, t, valid, 0, k * PERIOD_NS)


def noisy(n: int, std: float, seed: int = 1, base=(0.0, 0.0, -392.4)) -> list[ForceSample]:
    rng = random.Random(seed)
    out = []
    for k in range(n):
        f = (base[0] + rng.gauss(0, std), base[1] + rng.gauss(0, std), base[2] + rng.gauss(0, std))
        out.append(sample(k, f, (rng.gauss(0, std / 10), rng.gauss(0, std / 10), rng.gauss(0, std / 10))))
    return out


@given(st.integers(0, 31), st.floats(251.0, 2000.0), st.sampled_from([0, 1, 2]))
def test_one_overloaded_sample_anywhere_in_a_batch_is_found(where: int, magnitude: float, axis: int) -> None:
    batch = noisy(32, 0.3)
    f = list(LOAD_F)
    f[axis] += magnitude if axis < 2 else -magnitude
    batch[where] = sample(where, tuple(f))  # type: ignore[arg-type]
    why = first_over_limit(batch, LOAD_F, LOAD_T, LIMITS)
    assert why.startswith(("external force", "raw force")), why
    assert first_over_limit(batch[-1:] if where != 31 else batch[:1], LOAD_F, LOAD_T, LIMITS) == ""


def test_the_load_alone_is_no_overload_and_invalid_or_nonfinite_samples_are_judged_apart() -> None:
    assert first_over_limit(noisy(100, 0.3), LOAD_F, LOAD_T, LIMITS) == ""
    # the load's own 392 N would be an overload if it were not taken off
    assert first_over_limit(noisy(5, 0.3), (0.0, 0.0, 0.0), LOAD_T, LIMITS).startswith("external force")
    assert first_over_limit([sample(0, (5000.0, 0.0, 0.0), valid=False)], LOAD_F, LOAD_T, LIMITS) == ""
    assert first_over_limit([sample(0, (math.nan, 0.0, 0.0))], LOAD_F, LOAD_T, LIMITS).startswith("raw")
    assert first_over_limit([sample(0, (0.0, 0.0, -392.4), (0.0, 90.0, 0.0))], LOAD_F, LOAD_T,
                            LIMITS).startswith("external torque")


@settings(max_examples=50, deadline=None)
@given(st.floats(0.01, 5.0), st.integers(0, 1000))
def test_a_live_noisy_sensor_is_never_frozen(std: float, seed: int) -> None:
    live = Liveness(frozen_after_s=0.05)
    assert not any(live.observe(s) for s in noisy(2000, std, seed))
    assert live.events == 0


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 500), st.integers(8, 400))
def test_values_that_stop_changing_are_frozen_after_the_window(start: int, length: int) -> None:
    samples = noisy(start + length + 100, 0.3)
    stuck = samples[start]
    for k in range(start, start + length):
        samples[k] = sample(k, stuck.force, stuck.torque)  # the ADC froze; the sequence still counts
    live = Liveness(frozen_after_s=0.05)
    states = [live.observe(s) for s in samples]
    first_frozen = next((k for k, f in enumerate(states) if f), None)
    if length - 1 >= 50:  # the run spans 50 ms: frozen on the sample that completes it, not before
        assert first_frozen == start + 50, (first_frozen, start, length)
        assert live.events == 1
    else:
        assert first_frozen is None
    assert not states[-1]  # alive again after min_samples moving samples


def test_a_repeated_record_is_frozen_even_if_its_values_are_new() -> None:
    live = Liveness(frozen_after_s=0.02)
    samples = noisy(200, 0.3)
    repeated = [sample(k, s.force, s.torque, ft=1000) for k, s in enumerate(samples)]
    assert any(live.observe(s) for s in repeated)
    assert "repeats" in live.reason


def test_a_sensor_that_updates_now_and_then_stays_frozen() -> None:
    live = Liveness(frozen_after_s=0.05, min_samples=8)
    samples = noisy(2000, 0.3)
    out = []
    held = samples[0]
    for k, s in enumerate(samples):
        if k % 60 == 0:  # a new value every 60 ms, the same in between
            held = s
        out.append(live.observe(sample(k, held.force, held.torque)))
    assert out[100] and all(out[100:])


def test_tolerance_is_the_room_for_a_filtered_sensor() -> None:
    samples = noisy(500, 0.001)  # a hard-filtered sensor moves a thousandth of a newton
    exact, loose = Liveness(0.05, tolerance=0.0), Liveness(0.05, tolerance=0.01)
    assert not any(exact.observe(s) for s in samples)
    assert any(loose.observe(s) for s in samples)  # a tolerance above its noise: taken for frozen


def test_parameters_are_checked() -> None:
    for bad in ({"frozen_after_s": 0}, {"frozen_after_s": 0.05, "tolerance": -1},
                {"frozen_after_s": 0.05, "min_samples": 1}):
        with pytest.raises(ValueError):
            Liveness(**bad)


FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)


@given(st.lists(FLOATS, min_size=6, max_size=6), st.lists(FLOATS, min_size=6, max_size=6),
       st.floats(0.0, 10.0))
def test_close_is_the_per_value_test_and_a_nan_is_never_close(a: list[float], b: list[float],
                                                              tol: float) -> None:
    live = Liveness(0.05, tol)
    per_value = all(abs(x - y) <= tol for x, y in zip(a, b, strict=True))
    assert live._close(tuple(a), tuple(b)) == per_value
    if any(math.isnan(v) for v in (*a, *b)):
        assert not live._close(tuple(a), tuple(b))
