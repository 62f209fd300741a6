"""The controller's YAML holds what a person sets; the rotational axes and the period are derived.

Behaviour must not change: what the code derives from the shipped, shorter file is exactly what the
old file froze (all six axes written out, tests/data/controller_model_frozen.yaml). And the point of
deriving: editing the translational law moves the rotational axes with it.
"""

from __future__ import annotations

from pathlib import Path

import msgspec
import pytest
import yaml

from common.cell import CELL_FILE, load_service
from common.config import ConfigError
from core.params import GRIP_RADIUS_M, ModelParams, ModelSettings, cell_preset, rotational
from services.controller.config import ControllerConfig
from tests.conftest import REPO

CONFIG = REPO / "deploy" / "config"
FROZEN = Path(__file__).parent / "data" / "controller_model_frozen.yaml"


def frozen() -> ModelParams:
    return msgspec.convert(yaml.safe_load(FROZEN.read_text()), ModelParams, strict=True)


def with_model(tmp_path: Path, model: dict) -> Path:
    (tmp_path / CELL_FILE).write_text((CONFIG / CELL_FILE).read_text())
    path = tmp_path / "controller.yaml"
    path.write_text(yaml.safe_dump({"model": model}))
    return path


def test_the_derived_parameters_equal_the_values_the_old_file_froze() -> None:
    cfg = load_service(CONFIG / "controller.yaml", ControllerConfig, "cell1")
    assert cfg.model == frozen()
    assert cfg.model == cell_preset("proposed")  # and the code's own preset


def test_the_shipped_file_writes_no_rotational_axis_and_no_period() -> None:
    model = yaml.safe_load((CONFIG / "controller.yaml").read_text())["model"]
    assert "axes" not in model and "ts" not in model
    assert set(model) <= set(ModelSettings.__struct_fields__)


def test_editing_the_translational_law_moves_the_rotational_axes_with_it(tmp_path: Path) -> None:
    model = yaml.safe_load((CONFIG / "controller.yaml").read_text())["model"]
    model["translation"]["b_d"] = 150.0
    cfg = load_service(with_model(tmp_path, model), ControllerConfig, "cell1")
    r2 = GRIP_RADIUS_M**2
    assert [a.b_d for a in cfg.model.axes] == [150.0] * 3 + [pytest.approx(150.0 * r2)] * 3
    assert cfg.derived()["rotational_axes"]["b_d"] == pytest.approx(150.0 * r2)
    model["grip_radius"] = 1.0  # the lever arm changes the rotational law, not the translational one
    cfg = load_service(with_model(tmp_path, model), ControllerConfig, "cell1")
    assert cfg.model.axes[3] == rotational(cfg.model.axes[0], 1.0) and cfg.model.axes[3].b_d == 150.0


def test_the_period_is_the_cells_cycle(tmp_path: Path) -> None:
    path = with_model(tmp_path, {})
    spec = yaml.safe_load((tmp_path / CELL_FILE).read_text())
    spec["cycle"] = {"cycle_s": 0.012, "ipoc_per_cycle": 12}
    (tmp_path / CELL_FILE).write_text(yaml.safe_dump(spec))
    assert load_service(path, ControllerConfig, "cell1").model.cycle_s == 0.012


@pytest.mark.parametrize(("model", "fragment"), [
    ({"axes": [{}] * 6}, "$.model"),  # the old frozen form: six axes written out
    ({"ts": 0.004}, "$.model.ts"),  # the period is the cell's
    ({"translation": {"b_d": 500.0}}, "$.model.translation"),  # b_d above b_max
    ({"grip_radius": -0.5}, "$.model.grip_radius"),
])
def test_a_bad_model_section_is_refused_with_its_path(model: dict, fragment: str, tmp_path: Path) -> None:
    path = with_model(tmp_path, model)
    with pytest.raises(ConfigError) as err:
        load_service(path, ControllerConfig, "cell1")
    assert fragment in str(err.value) and str(path) in str(err.value), str(err.value)


def test_the_laws_old_a_max_is_refused_with_its_new_name(tmp_path: Path) -> None:
    """The law's |a|_max of eq. 7 and 9 was called a_max, like the cell's ramp limit (another quantity)."""
    path = with_model(tmp_path, {"translation": {"a_max": 1.75}})
    with pytest.raises(ConfigError, match=r"\$\.model\.translation\.a_max: no longer a setting: renamed "
                                          r"model\.translation\.abs_a_max"):
        load_service(path, ControllerConfig, "cell1")
    (tmp_path / "new").mkdir()
    ok = with_model(tmp_path / "new", {"translation": {"abs_a_max": 2.5}})
    assert load_service(ok, ControllerConfig, "cell1").model.axes[0].abs_a_max == 2.5
