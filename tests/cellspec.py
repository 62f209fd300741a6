"""Write a cell spec (cell.yaml) beside a test's service configs: the walls, payload and the cell name
live there now (common/cell.py), and a service refuses a spec for another cell than its --cell."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import msgspec
import yaml

from services.robot_gw.config import RobotGwConfig
from services.robot_gw.gate import Gate
from services.robot_gw.shell import gate_params


def write_cell(folder: Path, name: str, **facts: Any) -> Path:
    """``folder/cell.yaml`` with ``name`` and the given top-level facts (walls, payload, cycle, ...)."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "cell.yaml"
    path.write_text(yaml.safe_dump({"name": name, **facts}, sort_keys=False))
    return path


def gate_with(**changes: Any) -> Gate:
    """robot_gw's gate as built from the default config and cell spec, with ``changes`` to its params."""
    return Gate(msgspec.structs.replace(gate_params(RobotGwConfig()), **changes))
