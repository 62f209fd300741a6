"""The config tables of the READMEs, generated from the types, so that the docs cannot drift.

Each config field's description lives in its type (``Annotated[..., msgspec.Meta(description=...)]``);
this module walks the Structs (msgspec.inspect) and writes one Markdown table per config between
``<!-- configdoc: NAME -->`` and ``<!-- /configdoc -->`` in the file that documents it, as
ros2_controllers generates its parameter docs. tests/test_config_docs.py checks that the committed
tables are the generated ones.

    python -m common.configdoc            # rewrite the tables
    python -m common.configdoc --check    # exit 1 if a table differs from the types
    python -m common.configdoc show controller deploy/config/controller.yaml   # the effective config
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec
import yaml

REPO = Path(__file__).resolve().parent.parent

TARGETS: dict[str, tuple[str, str]] = {
    "cell": ("common.cell:CellSpec", "docs/DEPLOY.md"),
    "robot_gw": ("services.robot_gw.config:RobotGwConfig", "services/robot_gw/README.md"),
    "safety_walls": ("services.safety_walls.config:SafetyConfig", "services/safety_walls/README.md"),
    "controller": ("services.controller.config:ControllerConfig", "services/controller/README.md"),
    "sensor_gw": ("services.sensor_gw.config:SensorGwConfig", "services/sensor_gw/README.md"),
    "recorder": ("services.recorder.config:RecorderConfig", "services/recorder/README.md"),
}
"""Config name -> (its Struct, the file whose table documents it)."""

_BLOCK = re.compile(r"(<!-- configdoc: (\w+) -->\n)(.*?)(<!-- /configdoc -->)", re.S)


@dataclass(frozen=True)
class Row:
    """One documented field: its YAML path, type, default and description."""

    path: str
    type: str
    default: str
    description: str


def struct_of(ref: str) -> type:
    """``module:Name`` -> the class."""
    mod, _, name = ref.partition(":")
    return getattr(importlib.import_module(mod), name)


def _unwrap(t: Any) -> tuple[Any, str]:
    if isinstance(t, msgspec.inspect.Metadata):
        return t.type, (t.extra_json_schema or {}).get("description", "")
    return t, ""


def _struct_in(t: Any) -> Any:
    """The StructType inside ``t`` (directly, ``X | None``, or a tuple of one Struct type), or None."""
    if isinstance(t, msgspec.inspect.StructType):
        return t
    if isinstance(t, msgspec.inspect.UnionType):
        structs = [x for x in t.types if isinstance(x, msgspec.inspect.StructType)]
        return structs[0] if len(structs) == 1 else None
    if isinstance(t, msgspec.inspect.TupleType) and t.item_types:
        first = t.item_types[0]
        if isinstance(first, msgspec.inspect.StructType) and all(
                isinstance(x, msgspec.inspect.StructType) and x.cls is first.cls for x in t.item_types):
            return first
    return None


def _bounds(t: Any) -> str:
    out = []
    for name, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
        v = getattr(t, name, None)
        if v is not None:
            out.append(f"{sym} {v:g}" if isinstance(v, float | int) else f"{sym} {v}")
    return ", ".join(out)


def type_name(t: Any) -> str:
    """A short readable name of an inspected type, with its bounds."""
    names: dict[type, str] = {msgspec.inspect.FloatType: "float", msgspec.inspect.IntType: "int",
             msgspec.inspect.StrType: "str", msgspec.inspect.BoolType: "bool",
             msgspec.inspect.NoneType: "none"}
    if isinstance(t, msgspec.inspect.LiteralType):
        return " \\| ".join(json.dumps(v) for v in t.values)
    if isinstance(t, msgspec.inspect.UnionType):
        return " or ".join(type_name(x) for x in t.types)
    if isinstance(t, msgspec.inspect.TupleType):
        items = {type_name(x) for x in t.item_types}
        return f"{len(t.item_types)} x {items.pop()}" if len(items) == 1 else "tuple"
    if isinstance(t, msgspec.inspect.VarTupleType | msgspec.inspect.ListType):
        return f"list of {type_name(t.item_type)}"
    if isinstance(t, msgspec.inspect.DictType):
        return "mapping"
    if isinstance(t, msgspec.inspect.StructType):
        return t.cls.__name__
    base = names.get(type(t), type(t).__name__)
    bounds = _bounds(t)
    return f"{base} ({bounds})" if bounds else base


def _default(f: Any) -> str:
    if f.default is not msgspec.NODEFAULT:
        value = f.default
    elif f.default_factory is not msgspec.NODEFAULT:
        value = f.default_factory()
    else:
        return "required"
    if isinstance(value, msgspec.Struct):
        return "see below"
    if isinstance(value, tuple) and any(isinstance(v, msgspec.Struct) for v in value):
        return "built in (see the type)"
    if value is None:
        return "none"
    return f"`{json.dumps(msgspec.to_builtins(value))}`"


def rows(kind: type, prefix: str = "") -> list[Row]:
    """Every field of ``kind`` and of the Structs inside it, depth first, with YAML paths."""
    from common.cell import CELL_FILE, CellConfig

    out: list[Row] = []
    forms: dict[str, type] = getattr(kind, "FILE_FORMS", {})
    info = msgspec.inspect.type_info(kind)
    for f in info.fields:  # type: ignore[attr-defined]  # kind is a Struct class: its type_info is a StructType
        t, desc = _unwrap(f.type)
        path = f"{prefix}{f.name}"
        if f.name == "cell" and not prefix and issubclass(kind, CellConfig):
            out.append(Row(path, "path", f"`{json.dumps(CELL_FILE)}`", desc))
            continue
        if f.name in forms:  # written in another form (e.g. the controller's model: ModelSettings)
            form = forms[f.name]
            out.append(Row(path, form.__name__, "see below", desc))
            out.extend(rows(form, f"{path}."))
            continue
        inner = _struct_in(t)
        if inner is not None:
            many = isinstance(t, msgspec.inspect.TupleType)
            out.append(Row(path, type_name(t), _default(f), desc))
            out.extend(rows(inner.cls, f"{path}[i]." if many else f"{path}."))
            continue
        out.append(Row(path, type_name(t), _default(f), desc))
    return out


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def table(kind: type) -> str:
    """The Markdown table of ``kind``'s fields."""
    lines = ["| field | type | default | description |", "| --- | --- | --- | --- |"]
    for r in rows(kind):
        typ = r.type if "\\|" in r.type else _cell(r.type)
        lines.append(f"| `{r.path}` | {typ} | {r.default} | {_cell(r.description)} |")
    return "\n".join(lines) + "\n"


def render(text: str) -> str:
    """``text`` with every configdoc block replaced by its generated table."""

    def sub(m: re.Match) -> str:
        name = m.group(2)
        if name not in TARGETS:
            raise KeyError(f"unknown configdoc block {name!r}; known: {', '.join(TARGETS)}")
        note = (f"<!-- generated from {TARGETS[name][0]} by `python -m common.configdoc`; "
                "edit the descriptions in the type, not here -->\n")
        return m.group(1) + note + table(struct_of(TARGETS[name][0])) + m.group(4)

    return _BLOCK.sub(sub, text)


def stale(root: Path = REPO) -> list[Path]:
    """The documents whose tables differ from the types (or that lack their block)."""
    out = []
    for name, (_ref, doc) in TARGETS.items():
        path = root / doc
        text = path.read_text(encoding="utf-8")
        if f"<!-- configdoc: {name} -->" not in text or render(text) != text:
            out.append(path)
    return sorted(set(out))


def write(root: Path = REPO) -> list[Path]:
    """Rewrite every document's tables; returns the files that changed."""
    changed = []
    for path in sorted({root / doc for _ref, doc in TARGETS.values()}):
        text = path.read_text(encoding="utf-8")
        new = render(text)
        if new != text:
            path.write_text(new, encoding="utf-8")
            changed.append(path)
    return changed


def show(service: str, path: str, cell: str | None = None) -> str:
    """The effective config of ``service`` from ``path``: its own settings, the cell spec it names and
    what the code derives (the controller's six axes), as YAML."""
    from common.cell import load_cell, load_service

    if service == "cell":
        return yaml.safe_dump(msgspec.to_builtins(load_cell(path)), sort_keys=False)
    cfg: msgspec.Struct = load_service(path, struct_of(TARGETS[service][0]), cell)
    return yaml.safe_dump(msgspec.to_builtins(cfg), sort_keys=False)


def main(argv: list[str] | None = None) -> int:
    """Command line: rewrite (default), --check, or show SERVICE FILE."""
    p = argparse.ArgumentParser(prog="python -m common.configdoc", description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="exit 1 if a README table differs from the types")
    sub = p.add_subparsers(dest="cmd")
    s = sub.add_parser("show", help="print a service's effective config (cell spec and derived values)")
    s.add_argument("service", choices=sorted(TARGETS))
    s.add_argument("file")
    s.add_argument("--cell", default=None, help="refuse a spec for another cell than this")
    a = p.parse_args(argv)
    if a.cmd == "show":
        from common.config import ConfigError

        try:
            print(show(a.service, a.file, a.cell), end="")
        except ConfigError as exc:
            print(f"configdoc: {exc}", file=sys.stderr)
            return 2
        return 0
    if a.check:
        bad = stale()
        for path in bad:
            print(f"{path.relative_to(REPO)}: config table differs from the types; "
                  "run python -m common.configdoc", file=sys.stderr)
        return 1 if bad else 0
    for path in write():
        print(f"rewrote {path.relative_to(REPO)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
