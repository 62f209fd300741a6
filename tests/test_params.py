"""Parameters: the presets carry the documented SI values; a bad YAML is refused with the field path."""

from pathlib import Path

import msgspec
import pytest

from common.config import load, to_yaml
from core.params import (
    AxisParams,
    ModelParams,
    TankParams,
    cell_preset,
    paper_preset,
    unstable_preset,
)
from tests.conftest import refusal


def test_paper_preset_is_table1_in_si() -> None:
    p = paper_preset()
    assert (p.model, p.discretisation, p.cycle_s, p.tank.enabled) == ("proposed", "euler", 0.004, False)
    for ax in p.axes:
        assert (ax.m_d, ax.b_d, ax.b_min, ax.b_max) == (150.0, 120.0, 50.0, 180.0)
        assert (ax.l1, ax.l2, ax.alpha, ax.phi, ax.m_0, ax.beta) == (40.0, 10.0, 0.7, 0.2, 100.0, 8.0)
        assert (ax.gamma_scale, ax.eps, ax.deadband, ax.abs_a_max) == (1000.0, 0.99, 10.0, 1.75)
    assert paper_preset("fixed", "zoh").discretisation == "zoh"
    assert paper_preset("reference").model == "reference"


def test_a_max_follows_eq7_for_lambda1() -> None:
    ax = paper_preset().axes[0]
    # eq. 7: lambda_1 = (b_d - b'_min) / |a|_max  ->  (120 - 50) / 1.75 = 40
    assert ax.l1 == pytest.approx((ax.b_d - ax.b_min) / ax.abs_a_max)


def test_unstable_preset() -> None:
    p = unstable_preset("reference")
    assert p.model == "reference"
    for ax in p.axes:
        assert (ax.m_d, ax.b_d) == (25.0, 50.0)  # 0.025 * 1000 kg, 0.05 * 1000 N s/m
        assert ax.b_min <= ax.b_d <= ax.b_max


def test_cell_preset_rotational_axes_at_half_metre() -> None:
    p = cell_preset("fixed")
    assert (p.model, p.discretisation, p.tank.enabled) == ("fixed", "zoh", True)
    for ax in p.axes[:3]:
        assert (ax.m_d, ax.b_d, ax.deadband) == (150.0, 120.0, 10.0)
    for ax in p.axes[3:]:
        # r = 0.5 m: masses and dampings * r^2 = 0.25, lambda * r^3, beta * r, phi / r^2, a / r
        assert ax.m_d == pytest.approx(37.5)
        assert ax.b_d == pytest.approx(30.0)
        assert (ax.b_min, ax.b_max, ax.m_0) == pytest.approx((12.5, 45.0, 25.0))
        assert (ax.l1, ax.l2) == pytest.approx((5.0, 1.25))
        assert (ax.beta, ax.phi, ax.abs_a_max, ax.gamma_scale) == pytest.approx((4.0, 0.8, 3.5, 250.0))
        assert ax.deadband == pytest.approx(5.0)
    assert ModelParams() == cell_preset("proposed")


def test_unknown_model_name() -> None:
    with pytest.raises(ValueError, match="unknown model"):
        paper_preset("bogus")
    with pytest.raises(ValueError, match="unknown model"):
        cell_preset("bogus")


def test_cross_field_checks() -> None:
    with pytest.raises(ValueError, match="b_min <= b_d <= b_max"):
        AxisParams(b_min=130.0)
    with pytest.raises(ValueError, match="ref_b_low <= ref_b_high"):
        AxisParams(ref_b_low=200.0)
    with pytest.raises(ValueError, match="initial <= max"):
        TankParams(initial=3.0, max=1.0)


def write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "model.yaml"
    p.write_text(text)
    return p


def test_yaml_round_trip(tmp_path: Path) -> None:
    for preset in (paper_preset("reference"), unstable_preset(), cell_preset(), paper_preset("guarded")):
        assert load(write(tmp_path, to_yaml(preset)), ModelParams) == preset


def test_defaults_without_a_file() -> None:
    assert load(None, ModelParams) == cell_preset()


def _axes_yaml(bad_axis: int, bad: str) -> str:
    lines = ["axes:"]
    for i in range(6):
        lines.append(f"  - {{{bad}}}" if i == bad_axis else "  - {}")
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("model: bogus\n", "$.model"),
        ("discretisation: rk4\n", "$.discretisation"),
        ("cycle_s: 0\n", "$.cycle_s"),
        ("cycle_s: .nan\n", "$.cycle_s"),
        (_axes_yaml(2, "m_d: -1"), "$.axes[2].m_d"),
        (_axes_yaml(4, "b_min: 500"), "$.axes[4]"),
        (_axes_yaml(0, "alpha: 1.0"), "$.axes[0].alpha"),
        (_axes_yaml(5, "mass: 3"), "mass"),
        ("axes:\n  - {}\n  - {}\n", "$.axes"),
        ("tank: {initial: 5, max: 1}\n", "$.tank"),
        ("tank: {enabled: maybe}\n", "$.tank.enabled"),
    ],
)
def test_bad_yaml_refused_with_field_path(tmp_path: Path, text: str, fragment: str) -> None:
    assert fragment in refusal(tmp_path / "model.yaml", text, ModelParams)


def test_params_are_frozen() -> None:
    with pytest.raises(AttributeError):
        cell_preset().ts = 0.012  # type: ignore[misc]
    assert msgspec.structs.replace(cell_preset(), cycle_s=0.012).cycle_s == 0.012
