"""The recorder's configuration: the recording's file settings (recording.FileSettings: where files
go, how they rotate, how chunks are cut and compressed) and the service's own (its queue, health
period, niceness, the scene's cell spec).

Each field's description is in its type (the README table is generated from it:
``python -m common.configdoc``).
"""

from __future__ import annotations

from typing import Annotated, Any

import msgspec

from recording import FileSettings


def _d(text: str, **bounds: Any) -> msgspec.Meta:
    return msgspec.Meta(description=text, **bounds)


class RecorderConfig(FileSettings, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Settings of ``services.recorder`` (YAML, every field optional)."""

    queue_max: Annotated[int, _d(
        "Samples waiting for the writer thread; beyond this they are dropped and counted. Messages.",
        ge=100, le=10_000_000)] = 500_000
    health_period_s: Annotated[float, _d(
        "Period of the health query over the whole cell (each reply is recorded). Seconds.",
        gt=0.0, le=60.0)] = 1.0
    nice: Annotated[int, _d(
        "Niceness added to the process at start (lower priority than the control path; 0: unchanged).",
        ge=0, le=19)] = 10
    scene_from: Annotated[str, _d(
        "The cell spec, for the walls, payload and sensor mount of the 3D scene; a relative path is "
        "taken from this config's folder; empty or a missing file: a scene without walls.")] = "cell.yaml"
