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


METRE_WALLS: dict[str, Any] = {
    "position": [{"lo": -1.0, "hi": 1.0, "margin": 0.1, "h": 0.005}] * 3,
    "orientation": [{"lo": -0.5, "hi": 0.5, "margin": 0.1, "h": 0.02}] * 3,
    "centre_abc": [0.0, 0.0, 0.0],
}
"""Walls a metre around the origin (half a radian in rotation): far from every test's motion."""
NO_PAYLOAD: dict[str, Any] = {"mass": 0.0, "com": [0.0, 0.0, 0.0]}


def service_config(folder: Path, service: str, cell: str, own: dict[str, Any] | None = None,
                   **facts: Any) -> Path:
    """``folder/<service>.yaml`` naming a cell spec written beside it (``facts``), with the service's
    own fields ``own``."""
    write_cell(folder, cell, **facts)
    path = folder / f"{service}.yaml"
    path.write_text(yaml.safe_dump({"cell": "cell.yaml", **(own or {})}))
    return path


def gate_with(**changes: Any) -> Gate:
    """robot_gw's gate as built from the default config and cell spec, with ``changes`` to its params."""
    return Gate(msgspec.structs.replace(gate_params(RobotGwConfig()), **changes))
