"""The README config tables are generated from the types (common/configdoc.py): the committed ones must
be what the generator writes now, and every field must carry its description in its type."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
import yaml

from common import configdoc
from tests.conftest import REPO


def test_the_committed_tables_are_the_generated_ones() -> None:
    stale = configdoc.stale(REPO)
    assert stale == [], f"run python -m common.configdoc: {[str(p) for p in stale]}"


@pytest.mark.parametrize("name", sorted(configdoc.TARGETS))
def test_every_field_has_a_description_in_its_type(name: str) -> None:
    rows = configdoc.rows(configdoc.struct_of(configdoc.TARGETS[name][0]))
    assert rows
    missing = [r.path for r in rows if not r.description.strip()]
    assert missing == [], f"{name}: fields without msgspec.Meta(description=...): {missing}"


def test_a_drifted_table_is_found_and_rewritten(tmp_path: Path) -> None:
    for _ref, doc in configdoc.TARGETS.values():
        (tmp_path / doc).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(REPO / doc, tmp_path / doc)
    readme = tmp_path / "services" / "robot_gw" / "README.md"
    readme.write_text(readme.read_text().replace("| `wait_budget` |", "| `wait_budget_s` |"))
    assert configdoc.stale(tmp_path) == [readme]
    assert configdoc.write(tmp_path) == [readme] and configdoc.stale(tmp_path) == []


def test_show_prints_the_controllers_derived_axes(capsys: pytest.CaptureFixture[str]) -> None:
    assert configdoc.main(["show", "controller", str(REPO / "deploy" / "config" / "controller.yaml"),
                           "--cell", "cell1"]) == 0
    shown = yaml.safe_load(capsys.readouterr().out)
    axes = shown["model"]["axes"]
    assert len(axes) == 6 and axes[0]["b_d"] == 120.0 and axes[3]["b_d"] == pytest.approx(30.0)
    assert shown["model"]["cycle_s"] == shown["cell"]["cycle"]["cycle_s"] == 0.004
