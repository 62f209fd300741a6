"""docs/SAFETY.md classifies every file of the folders the robot's motion comes from: a new file there
is either on the motion path (reviewed as safety-relevant) or says why it is not."""

from __future__ import annotations

import fnmatch
import re

from tests.conftest import REPO

FOLDERS = ("core", "common", "services/sensor_gw", "services/controller", "services/safety_walls",
           "services/robot_gw", "services/recorder", "recording", "deploy/zenoh", "deploy/config")
KINDS = ("*.py", "*.json5", "*.yaml")


def listed() -> tuple[list[str], list[str]]:
    """The patterns of the two tables (on the motion path, not on it), in the order written."""
    text = (REPO / "docs" / "SAFETY.md").read_text()
    on, _, off = text.partition("## In the same folders, not on the motion path")
    def cells(part: str) -> list[str]:
        return re.findall(r"^\| ([\w/*.]+\.(?:py|json5|yaml)) \|", part, flags=re.M)
    return cells(on), cells(off)


def files() -> list[str]:
    out = []
    for folder in FOLDERS:
        for kind in KINDS:
            out += [str(p.relative_to(REPO)) for p in (REPO / folder).glob(kind) if p.name != "__init__.py"]
    return sorted(out)


def test_every_file_of_the_motion_folders_is_classified_once() -> None:
    on, off = listed()
    assert on and off
    unclassified = [f for f in files() if not any(fnmatch.fnmatch(f, p) for p in on + off)]
    assert unclassified == [], f"add these to docs/SAFETY.md: {unclassified}"
    both = [f for f in files() if any(fnmatch.fnmatch(f, p) for p in on)
            and any(fnmatch.fnmatch(f, p) for p in off)]
    assert both == [], f"in both tables of docs/SAFETY.md: {both}"


def test_every_listed_file_exists() -> None:
    on, off = listed()
    missing = [p for p in on + off if not list(REPO.glob(p))]
    assert missing == [], f"docs/SAFETY.md names files that are not in the tree: {missing}"
