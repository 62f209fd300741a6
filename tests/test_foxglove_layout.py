"""The shipped Foxglove layout is the generator's output and names only topics and fields that a
recording really has (checked on a recording the writer makes)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from common.messages import Keys
from hrc.tools import foxglove_layout
from tests.conftest import REPO
from tests.test_foxglove_scene import write_cell

SHIPPED = REPO / "deploy" / "foxglove" / "hrc-cell.json"


def test_shipped_layout_is_the_generators_output() -> None:
    assert SHIPPED.read_text() == foxglove_layout.render("cell1"), "run: python -m hrc.tools.foxglove_layout"


def test_every_plotted_path_exists_in_a_recording(tmp_path: Path) -> None:
    from recording import scene
    from tests import test_foxglove_scene as t

    params, _ = scene.load_scene(t.SUPERVISOR_CONFIG)
    got = write_cell(tmp_path, params, n=20)
    latest = {topic: obj for topic, _, obj, _ in got}
    doc = foxglove_layout.layout(t.KEYS.cell)
    panels = doc["configById"]
    assert {p.split("!")[0] for p in panels} >= {"3D", "Plot", "StateTransitions", "RosOut"}
    n = 0
    for cfg in panels.values():
        for path in cfg.get("paths", []):
            topic, field, index = re.fullmatch(r'"([^"]+)"\.(\w+)\[(\d)\]', path["value"]).groups()
            assert topic in latest, topic
            assert isinstance(latest[topic][field], list), path["value"]  # a per-axis field of the message
            assert int(index) < 6
            n += 1
    assert n == 3 + 6 * 5  # force xyz; velocity, b_v, m_v, intention, zones per axis
    for topic in panels["3D!cell"]["topics"]:
        assert topic in latest
    # every panel placed in the mosaic exactly once
    placed = re.findall(r'"(\w+![\w_]+)"', json.dumps(doc["layout"]))
    assert sorted(placed) == sorted(panels)
    assert Keys("cell1").prefix in SHIPPED.read_text()
