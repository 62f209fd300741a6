"""The tools' boundaries (issue 9): bench/ is a package that reaches the services only through their
public entry points, never imports tests/, and edits no import path; ports, child environments and
unit factors are written once (common.procs, core.units)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from tests.conftest import REPO

BENCH = sorted((REPO / "bench").glob("*.py"))
PACKAGES = ("common", "core", "recording", "sim", "services", "hrc", "bench", "tests")
TWINS = ("def free_port", "def child_env", "NS_PER_S =", "MM_PER_M =", "MS_PER_NS =", "NS_PER_MS =")


def imports(path: Path) -> list[str]:
    """Every module a file imports, ``from a.b import c`` as ``a.b.c`` (the name may be a module)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            out += [f"{node.module}.{a.name}" for a in node.names]
    return out


def test_bench_is_a_package() -> None:
    assert (REPO / "bench" / "__init__.py").is_file()
    assert len(BENCH) > 5


@pytest.mark.parametrize("path", BENCH, ids=lambda p: p.name)
def test_a_benchmark_imports_no_test_and_no_service_internal(path: Path) -> None:
    text = path.read_text()
    assert "sys.path" not in text and "noqa: E402" not in text
    for name in imports(path):
        assert not name.startswith("tests."), f"{path.name} imports {name}"
        if name.startswith("services."):
            # services.<svc>.<Name>: a name the service's package exports as its public API
            parts = name.split(".")
            assert len(parts) == 3, f"{path.name} imports {name}, inside a service"
            public = ast.parse((REPO / "services" / parts[1] / "__init__.py").read_text())
            exported = [n.value for a in ast.walk(public) if isinstance(a, ast.Assign)
                        and any(getattr(t, "id", "") == "__all__" for t in a.targets)
                        for n in a.value.elts]  # type: ignore[attr-defined]
            assert parts[2] in exported, f"{path.name} imports {name}, not in services.{parts[1]}.__all__"


def test_the_helpers_and_unit_factors_are_written_once() -> None:
    found = []
    for pkg in PACKAGES:
        for path in (REPO / pkg).rglob("*.py"):
            if (path.name, path.parent.name) in (("procs.py", "common"), ("units.py", "core")):
                continue
            for line in path.read_text().splitlines():
                if any(re.match(rf"\s*{re.escape(t)}", line) for t in TWINS):
                    found.append(f"{path.relative_to(REPO)}: {line.strip()}")
    assert not found, "\n".join(found)


def test_the_model_names_come_from_core_params() -> None:
    from core.admittance import MODELS
    from core.params import MODEL_NAMES
    from hrc.experiments.plots import MODEL_STYLES

    assert MODELS is MODEL_NAMES  # one tuple, two names for it
    assert set(MODEL_STYLES) == set(MODEL_NAMES), "every model, and only models, has its own plot style"
    literal = re.compile(r"""\(\s*["']fixed["']\s*,\s*["']reference["']""")
    spelled = [str(p.relative_to(REPO)) for pkg in ("common", "sim", "services", "hrc", "bench")
               for p in (REPO / pkg).rglob("*.py") if literal.search(p.read_text())]
    assert not spelled, f"model names spelled out again (use core.params.MODEL_NAMES): {spelled}"


BELOW: dict[str, set[str]] = {
    "core": set(),  # the ground: the laws, the ramps, frames, payload, units and the vectors
    "common": {"core"},  # messages, config, the cell spec, the runner, the bus: built on core
    "recording": {"core", "common"},  # the MCAP files: the recorder service's and the tools'
    "sim": {"core", "common"},  # the stand-ins never borrow the services they check
    "services": {"core", "common", "recording"},
}
"""Which of the project's own packages each layer may import (standard library and third-party
packages aside): the layers of docs/ARCHITECTURE.md, checked file by file."""
OURS = ("core", "common", "recording", "sim", "services", "hrc", "bench", "tests")


@pytest.mark.parametrize("layer", sorted(BELOW))
def test_each_layer_imports_only_the_layers_below_it(layer: str) -> None:
    wrong = []
    for path in sorted((REPO / layer).rglob("*.py")):
        for name in imports(path):
            top = name.split(".")[0]
            if top in OURS and top != layer and top not in BELOW[layer]:
                wrong.append(f"{path.relative_to(REPO)} imports {name}")
    assert not wrong, "\n".join(wrong)


def test_no_service_imports_another() -> None:
    """Each service is its own process and its own folder: what two share lives in common/ or core/."""
    wrong = [f"{path.relative_to(REPO)} imports {name}"
             for path in sorted((REPO / "services").rglob("*.py"))
             for name in imports(path)
             if name.startswith("services.") and len(path.relative_to(REPO / "services").parts) > 1
             and name.split(".")[1] != path.relative_to(REPO / "services").parts[0]]
    assert not wrong, "\n".join(wrong)


def _recording_api() -> set[str]:
    tree = ast.parse((REPO / "recording" / "__init__.py").read_text())
    return {n.value for a in ast.walk(tree) if isinstance(a, ast.Assign)
            and any(getattr(t, "id", "") == "__all__" for t in a.targets)
            for n in a.value.elts}  # type: ignore[attr-defined]


@pytest.mark.parametrize("user", ["services", "hrc", "bench"])
def test_the_recording_library_is_used_only_through_its_public_api(user: str) -> None:
    """The recorder service and the tools import ``recording.<Name>`` for a name of its ``__all__``,
    never one of its modules: the library's inside can change without them."""
    api = _recording_api()
    assert {"RecordingWriter", "FileSettings", "iter_messages", "salvage_unfinished"} <= api
    wrong = [f"{path.relative_to(REPO)} imports {name}"
             for path in sorted((REPO / user).rglob("*.py")) for name in imports(path)
             if name.split(".")[0] == "recording"
             and not (name.count(".") == 1 and name.split(".")[1] in api)]
    assert not wrong, "\n".join(wrong)


def test_the_recorder_service_writes_with_the_library() -> None:
    """The service keeps no MCAP code of its own: its writer and salvage are the library's."""
    names = {n for p in (REPO / "services" / "recorder").glob("*.py") for n in imports(p)}
    assert {"recording.RecordingWriter", "recording.salvage"} <= names
    assert not any(n.startswith("mcap") for n in names), sorted(n for n in names if n.startswith("mcap"))


HRC_ROOMS = ("cell", "tools", "experiments")
"""hrc's folders; the modules directly under hrc/ (argcheck, findcell, zenohcfg, cli) are its plumbing."""
HRC_MAY: dict[str, tuple[set[str], set[str]]] = {
    # room: (hrc rooms it may import, the project's other packages it may import)
    "plumbing": ({"plumbing"}, {"core", "common"}),
    "tools": ({"plumbing", "tools"}, {"core", "common", "recording", "services"}),
    "cell": ({"plumbing", "tools", "cell"}, {"core", "common", "recording", "services", "sim"}),
    "experiments": ({"plumbing", "experiments"}, {"core", "common", "sim"}),
}
"""The layers of hrc/ (docs/ARCHITECTURE.md, Layers): running a cell may show the tools' views; a
tool never reaches into a running cell or the experiments; the experiments run no cell at all."""
SERVICE_MODULES: dict[str, set[str]] = {"tools": {"config"}, "cell": {"config", "rsi"}}
"""What of a service hrc may import: its config type (tools and cell), robot_gw's RSI codec (hrc
check and kuka-files write and read the robot's side of it)."""


def _hrc_room(path_or_name: str) -> str:
    parts = path_or_name.split(".")
    return parts[1] if len(parts) > 2 and parts[1] in HRC_ROOMS else "plumbing"


@pytest.mark.parametrize("room", sorted(HRC_MAY))
def test_each_hrc_room_imports_only_what_its_layer_allows(room: str) -> None:
    rooms, packages = HRC_MAY[room]
    paths = [p for p in sorted((REPO / "hrc").rglob("*.py"))
             if _hrc_room(".".join(p.relative_to(REPO).with_suffix("").parts)) == room]
    assert paths, f"no module in hrc's {room}"
    wrong = []
    for path in paths:
        for name in imports(path):
            top = name.split(".")[0]
            if top == "hrc":
                if _hrc_room(name) not in rooms:
                    wrong.append(f"{path.relative_to(REPO)} imports {name}")
            elif top in OURS and top not in packages:
                wrong.append(f"{path.relative_to(REPO)} imports {name}")
            elif top == "services" and (len(name.split(".")) < 3
                                        or name.split(".")[2] not in SERVICE_MODULES.get(room, set())):
                wrong.append(f"{path.relative_to(REPO)} imports {name}: not a service's config")
    assert not wrong, "\n".join(wrong)


def test_the_hrc_command_offers_every_room_and_nothing_is_left_at_the_top() -> None:
    """Each sub-command's module sits in its room; hrc/ itself holds only the plumbing."""
    from hrc.cli import COMMANDS

    assert {module.split(".")[1] for module in COMMANDS.values()} == set(HRC_ROOMS)
    top = sorted(p.stem for p in (REPO / "hrc").glob("*.py"))
    assert top == ["__init__", "__main__", "argcheck", "cli", "findcell", "zenohcfg"], top
