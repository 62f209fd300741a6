"""What the property tests of the admittance laws share: random force sequences, how long each force
is held, and the parameter presets they run from."""

from __future__ import annotations

from collections.abc import Iterator

import msgspec
from hypothesis import strategies as st

from core.admittance import N_AXES, AdmittanceModel, ModelState, StepOut
from core.params import ModelParams, cell_preset, paper_preset, unstable_preset

ZERO = [0.0] * N_AXES

PRESETS = st.sampled_from(["paper", "cell", "unstable"])
DISCRETISATIONS = st.sampled_from(["zoh", "euler"])


def wrench_sequences(peak_x_n: float, max_size: int) -> st.SearchStrategy[list[tuple[float, ...]]]:
    """Lists of six-axis wrenches: x up to ``peak_x_n``, the other axes a hand's forces and torques."""
    return st.lists(
        st.tuples(
            st.floats(min_value=-peak_x_n, max_value=peak_x_n, allow_nan=False),
            st.floats(min_value=-60.0, max_value=60.0, allow_nan=False),
            st.sampled_from([0.0, 15.0, -15.0, 40.0]),
            st.floats(min_value=-20.0, max_value=20.0, allow_nan=False),
            st.just(0.0),
            st.floats(min_value=-10.0, max_value=10.0, allow_nan=False),
        ),
        min_size=1,
        max_size=max_size,
    )


def hold_counts(most: int, max_size: int) -> st.SearchStrategy[list[int]]:
    """For each wrench of a sequence, how many cycles it is held (1 to ``most``)."""
    return st.lists(st.integers(min_value=1, max_value=most), min_size=1, max_size=max_size)


def drive(model: AdmittanceModel, wrenches: list, holds: list[int]) -> Iterator[tuple[ModelState, StepOut]]:
    """Step the model through the wrenches, each held its count of cycles: (state before, output)."""
    for w, n in zip(wrenches, holds, strict=False):
        for _ in range(n):
            prev = model.state
            yield prev, model.step(w)


def assert_coasts_to_rest(model: AdmittanceModel, wrenches: list, holds: list[int], n_free: int) -> None:
    """Drive the model with the wrenches (each held its count of cycles), then release: for ``n_free``
    force-free cycles no axis reverses or speeds up, and an axis at rest stays at rest."""
    for _ in drive(model, wrenches, holds):
        pass
    v_prev = model.state.v
    for _ in range(n_free):
        out = model.step(ZERO)
        for j in range(N_AXES):
            assert out.v[j] * v_prev[j] >= 0.0  # same sign or zero
            assert abs(out.v[j]) <= abs(v_prev[j])  # and never faster
            if v_prev[j] == 0.0:
                assert out.v[j] == 0.0  # once at rest, stays at rest
        v_prev = out.v


def preset_params(preset: str, model: str, disc: str) -> ModelParams:
    """One model's parameters from a preset (paper, unstable or the cell's) with this discretisation."""
    if preset == "paper":
        return paper_preset(model, disc)
    if preset == "unstable":
        return unstable_preset(model, disc)
    return msgspec.structs.replace(cell_preset(model), discretisation=disc)
