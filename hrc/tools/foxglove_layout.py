"""The Foxglove layout of a cell: ``python -m hrc.tools.foxglove_layout [--cell NAME] > layout.json``.

deploy/foxglove/hrc-cell.json is this module's output for cell ``cell1`` (tests/test_foxglove_layout.py
checks it), so the topics it names cannot drift from the recording's. Panels: the 3D scene (frame
transforms, walls, payload, force and velocity arrows), plots of the measured force, the commanded
velocity, b_v (eq. 6-7) and m_v (eq. 8-10) per axis, the intention and the
supervisor's zones per axis as state transitions, and the log.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from common.messages import DEFAULT_CELL, Keys
from core.vectors import AXES

COLOURS = ("#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4")


def _path(topic: str, field: str, i: int | None = None, label: str | None = None) -> dict[str, Any]:
    index = f"[{i}]" if i is not None else ""
    out = {"value": f'"{topic}".{field}{index}', "enabled": True, "timestampMethod": "receiveTime"}
    if label:
        out["label"] = label
    if i is not None:
        out["color"] = COLOURS[i % len(COLOURS)]
    return out


def _plot(title: str, paths: list[dict[str, Any]]) -> dict[str, Any]:
    return {"title": title, "paths": paths, "showXAxisLabels": True, "showYAxisLabels": True,
            "showLegend": True, "legendDisplay": "floating", "isSynced": True, "xAxisVal": "timestamp",
            "followingViewWidth": 20}


def layout(cell: str) -> dict[str, Any]:
    """The layout document for one cell's topics."""
    k = Keys(cell)
    tf, walls, scene = (f"{k.prefix}/foxglove/{n}" for n in ("tf", "walls", "scene"))
    per_axis = [(i, a) for i, a in enumerate(AXES)]
    config: dict[str, Any] = {
        "3D!cell": {
            "followTf": "base", "followMode": "follow-pose",
            "cameraState": {"perspective": True, "distance": 3.5, "phi": 55, "thetaOffset": 35,
                            "targetOffset": [1.2, 0, 1.0], "target": [0, 0, 0],
                            "targetOrientation": [0, 0, 0, 1], "fovy": 45, "near": 0.01, "far": 100},
            "scene": {"transforms": {"showLabel": True, "axisScale": 1.0}},
            "transforms": {"frame:flange": {"visible": True}, "frame:tool": {"visible": True}},
            "topics": {tf: {"visible": True}, walls: {"visible": True}, scene: {"visible": True}},
            "layers": {"grid": {"layerId": "foxglove.Grid", "visible": True, "frameId": "base", "size": 4,
                                "divisions": 40, "position": [0, 0, 0], "rotation": [0, 0, 0]}},
        },
        "Plot!force": _plot("force, sensor frame (N)",
                            [_path(k.wrench, "force", i, f"F{a}") for i, a in per_axis[:3]]),
        "Plot!velocity": _plot("commanded velocity (m/s, rad/s)",
                               [_path(k.command, "velocity", i, a) for i, a in per_axis]),
        "Plot!b_v": _plot("b_v, damping per axis (eq. 6-7)",
                          [_path(k.command, "b_v", i, a) for i, a in per_axis]),
        "Plot!m_v": _plot("m_v, mass per axis (eq. 8-10)",
                          [_path(k.command, "m_v", i, a) for i, a in per_axis]),
        "StateTransitions!intention": {
            "title": "intention: 0 quiescence, 1 acceleration, 2 deceleration, 3 stopping",
            "paths": [_path(k.command, "intention", i, a) for i, a in per_axis], "isSynced": True},
        "StateTransitions!zones": {
            "title": "supervisor's zones: 0 inside, 1 between the walls, 2 beyond",
            "paths": [_path(k.safety_status, "zones", i, a) for i, a in per_axis], "isSynced": True},
        "RosOut!log": {"searchTerms": [], "minLogLevel": 1},
    }
    mosaic = {
        "direction": "row", "splitPercentage": 42,
        "first": {"direction": "column", "splitPercentage": 70, "first": "3D!cell", "second": "RosOut!log"},
        "second": {
            "direction": "column", "splitPercentage": 66,
            "first": {"direction": "column", "splitPercentage": 50,
                      "first": {"direction": "row", "first": "Plot!force", "second": "Plot!velocity"},
                      "second": {"direction": "row", "first": "Plot!b_v", "second": "Plot!m_v"}},
            "second": {"direction": "row", "first": "StateTransitions!intention",
                       "second": "StateTransitions!zones"},
        },
    }
    return {"configById": config, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0}, "layout": mosaic}


def render(cell: str) -> str:
    """The layout as the JSON text shipped in deploy/foxglove/."""
    return json.dumps(layout(cell), indent=2) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Print the layout for ``--cell``."""
    ap = argparse.ArgumentParser(prog="python -m hrc.tools.foxglove_layout",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--cell", default=DEFAULT_CELL)
    args = ap.parse_args(argv)
    sys.stdout.write(render(Keys(args.cell).cell))
    return 0


if __name__ == "__main__":
    sys.exit(main())
