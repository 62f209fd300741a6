"""Live law parameters (services/controller/params.py, ControllerCore.set_param, hrc param --persist)."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from common.cell import CellSpec, load_service
from common.config import ConfigError
from common.messages import RobotState, Wrench
from core.params import ModelSettings, cell_preset
from core.payload import PayloadParams
from hrc.cell import plan
from hrc.cell.up import write_configs
from hrc.tools.param import persist
from services.controller import params
from services.controller.config import ControllerConfig
from services.controller.pipeline import ControllerCore
from services.controller.shell import core_params

MS = 1_000_000
PAYLOAD = PayloadParams(mass=0.0, com=(0.0, 0.0, 0.0))  # nothing on the sensor: the push is the reading


def test_names_and_a_valid_change() -> None:
    s = ModelSettings()
    assert params.names(s)["translation.b_d"] == 120.0 and params.names(s)["grip_radius"] == 0.5
    new = params.with_value(s, "translation.b_d", "160")
    assert new.translation.b_d == 160.0 and new.translation.m_d == s.translation.m_d
    assert new.params(0.004).axes[3].b_d == pytest.approx(160.0 * 0.25)  # the rotational axes follow


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("translation.b_d", "5000", "b_min <= b_d <= b_max"),
    ("translation.m_d", "-1", "$.model.translation.m_d"),
    ("translation.alpha", "1.0", "$.model.translation.alpha"),
    ("grip_radius", "9", "$.model.grip_radius"),
    ("translation.b_d", "fast", "expected a number"),
    ("translation.b_d", "nan", "finite"),
    ("translation.nope", "1", "not a parameter"),
])
def test_a_refused_value_names_the_field_and_the_reason(name: str, value: str, reason: str) -> None:
    with pytest.raises(params.ParamError, match=None) as exc:
        params.with_value(ModelSettings(), name, value)
    assert reason in str(exc.value)


def test_settings_of_gives_back_the_derived_params() -> None:
    for model in ("proposed", "guarded"):
        p = cell_preset(model)
        assert params.settings_of(p).params(p.cycle_s) == p


@settings(max_examples=200, deadline=None)
@given(st.floats(50.0, 180.0), st.floats(50.0, 180.0), st.floats(20.0, 400.0), st.floats(0.0, 1.0))
def test_every_blend_of_two_valid_laws_is_valid(b1: float, b2: float, m2: float, k: float) -> None:
    old = cell_preset("proposed")
    new = params.with_value(params.with_value(params.settings_of(old), "translation.b_d", b2),
                            "translation.m_d", m2).params(old.cycle_s)
    old = params.with_value(params.settings_of(old), "translation.b_d", b1).params(old.cycle_s)
    mid = params.blend(old, new, k)  # AxisParams' own checks ran on every axis
    assert min(b1, b2) - 1e-9 <= mid.axes[0].b_d <= max(b1, b2) + 1e-9


def run_drag(new_b: float | None, push: float, blend: bool = True) -> np.ndarray:
    """The controller's commanded x steps under a steady push, b_d changed at cycle 300."""
    cfg = ControllerConfig(cell=CellSpec(payload=PAYLOAD), model=cell_preset("fixed"))
    core = ControllerCore(core_params(cfg))
    w = Wrench(seq=1, stamp_ns=1, force=(push, 0.0, 0.0), torque=(0.0, 0.0, 0.0), valid=True)
    steps = []
    for k in range(600):
        if k == 300 and new_b is not None:
            if blend:
                core.set_param("translation.b_d", new_b, 0)
            else:  # the bump this avoids: the new law from one cycle to the next
                core.model.retune(params.with_value(core.settings, "translation.b_d", new_b).params(0.004))
        st_ = RobotState(seq=k + 1, stamp_ns=1, ipoc=4 * (k + 1), pose=(1.0, 0.0, 1.0, 0.0, 0.0, 0.0))
        out, _ = core.step(st_, w, 1 * MS)
        steps.append(out.delta[0])
    return np.array(steps)


@settings(max_examples=12, deadline=None)
@given(st.floats(50.0, 180.0), st.floats(20.0, 60.0))
def test_a_damping_change_during_a_drag_is_bumpless(new_b: float, push: float) -> None:
    """The commanded step keeps moving continuously through a change (no step change above a_max ts^2)
    and its acceleration changes over the blend, not in one cycle: the change of the step's change is
    never larger than when the new law is switched in at once."""
    steps = run_drag(new_b, push)
    a_max_step = 2.0 * 0.004**2  # the cell's a_max * ts^2
    assert np.abs(np.diff(steps)).max() <= a_max_step
    switched = run_drag(new_b, push, blend=False)
    jerk, jerk_switched = np.abs(np.diff(steps, 2))[297:], np.abs(np.diff(switched, 2))[297:]
    assert jerk.max() <= jerk_switched.max() + 1e-15


def test_persist_writes_the_yaml_and_refuses_a_bad_value(tmp_path) -> None:
    write_configs(tmp_path, plan.sim_config_data(tmp_path, "proposed"))
    config = tmp_path / "controller.yaml"
    persist(config, "translation.b_d", 160.0)
    assert load_service(config, ControllerConfig).model.axes[0].b_d == 160.0
    before = config.read_text()
    with pytest.raises(ConfigError):
        persist(config, "translation.b_d", 5000.0)
    assert config.read_text() == before
    assert not (tmp_path / "controller.yaml.tmp").exists()
    assert msgspec.yaml.decode(before)["model"]["translation"]["b_d"] == 160.0
