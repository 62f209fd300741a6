"""``hrc check DIR``: load every config of a deployment without starting anything; say what would start.

DIR is a deployment's folder (deploy/: compose files, config/, zenoh/) or an ``hrc up`` run
directory (the services' YAML files, cell.yaml and zenoh/ side by side). Each service's YAML is
loaded with the loader the service uses (common.cell.load_service, with the cell spec it names and
the --cell its command gives), each Zenoh json5 with Zenoh's own parser; the compose files'
references (the commands' --config, --zenoh, --scene, --rsi-config, the files a Zenoh config names)
are followed through the mounts to the files on this host. Every problem is reported, with the
file and the field path; when a file has several bad fields, each top-level one is named.

Nothing here starts a process or opens a session: :func:`check` reads files and returns a
:class:`Report`, :func:`render` turns it into text, :func:`run` prints it and exits 0 (everything
would start) or 2 (it would not).
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import msgspec
import yaml
import zenoh

from common.cell import CELL_FILE, CellConfig, CellSpec, cell_path, load_service
from common.config import ConfigError, from_mapping, read_mapping
from common.messages import DEFAULT_CELL, SERVICES
from common.runner import EXIT_OK, EXIT_REFUSED
from hrc import zenohcfg
from recording import scene_for
from services.controller.config import ControllerConfig
from services.recorder.config import RecorderConfig
from services.robot_gw.config import RobotGwConfig
from services.robot_gw.rsi import parse_rsi_config
from services.safety_walls.config import SafetyConfig
from services.sensor_gw.config import SensorGwConfig

PROG = "hrc check"
CONFIG_TYPES: dict[str, type] = {"sensor_gw": SensorGwConfig, "controller": ControllerConfig,
                                 "safety_walls": SafetyConfig, "robot_gw": RobotGwConfig,
                                 "recorder": RecorderConfig}
"""Each service's config type, as its __main__ loads it."""
COMPOSE_NAME = re.compile(r"^(docker-)?compose(\.[A-Za-z0-9_\-]+)?\.ya?ml$")
ZENOH_DIR = "zenoh"
MAX_ROUNDS = 64  # bad top-level fields reported per file, at most
TLS_FILES = ("root_ca_certificate", "connect_certificate", "connect_private_key", "listen_certificate",
             "listen_private_key")
CLIENT_TLS_FILES = TLS_FILES[1:3]  # the identity's client certificate and key: <identity>.pem / .key
SERVER_TLS_FILES = TLS_FILES[3:]  # its server certificate and key: <server_cn(identity)>.pem / .key
RUN_DIR_ZENOH = (zenohcfg.ROUTER, *SERVICES, zenohcfg.MONITOR)
"""The Zenoh configs an ``hrc up`` run needs (the operator's is written too, and checked if present)."""

Level = Literal["error", "note"]


@dataclass(frozen=True)
class Finding:
    """One problem (error: it would not start as meant) or one thing not checked (note)."""

    level: Level
    where: str
    reason: str

    def line(self) -> str:
        """The finding as one line."""
        return f"{self.level}: {self.where}: {self.reason}" if self.where else f"{self.level}: {self.reason}"


@dataclass(frozen=True)
class Start:
    """One process that would start: where it is declared, what it is, its key settings."""

    source: str
    name: str
    settings: tuple[tuple[str, str], ...]


@dataclass
class Report:
    """What :func:`check` found: the processes that would start and every finding."""

    root: str
    starts: list[Start] = field(default_factory=list)
    findings: list[Finding] = field(default_factory=list)

    @property
    def errors(self) -> list[Finding]:
        """The findings that stop the deployment."""
        return [f for f in self.findings if f.level == "error"]

    def add(self, level: Level, where: str, reason: str) -> None:
        """Record a finding once (the same file is often reached from several places)."""
        f = Finding(level, where, reason)
        if f not in self.findings:
            self.findings.append(f)


# -- one YAML file, every error ---------------------------------------------------------------------
_AT = re.compile(r"- at `\$\.([A-Za-z_][A-Za-z0-9_]*)")
_UNKNOWN = re.compile(r"unknown field `([^`]+)`")
_OURS = re.compile(r"(?:^|: )\$\.([A-Za-z_][A-Za-z0-9_]*)")


def top_key(message: str) -> str | None:
    """The top-level field a loader's message is about (``$.limits.speed`` -> ``limits``), if it names one."""
    if m := _AT.search(message):
        return m.group(1)
    if (m := _UNKNOWN.search(message)) and "- at `" not in message:
        return m.group(1)
    if m := _OURS.search(message):
        return m.group(1)
    return None


def every_error(data: dict[str, Any], load: Callable[[dict[str, Any]], object],
                relax: Callable[[str], bool] = lambda _message: False) -> tuple[list[str], object]:
    """Every top-level field's error: load, drop the field the error names, load again.

    ``relax(message)`` is asked about an error no field can be dropped for; True means the loader
    changed (e.g. stopped comparing the cell's name) and another round makes sense. Returns the
    messages and, if the file loads, what it loaded (None otherwise).
    """
    errors: list[str] = []
    data = dict(data)
    for _ in range(MAX_ROUNDS):
        try:
            result = load(data)
        except ConfigError as exc:
            message = str(exc)
            errors.append(message)
            key = top_key(message)
            if key is None or key == "cell" or key not in data:
                if relax(message):
                    continue
                break
            del data[key]
            continue
        return errors, (None if errors else result)
    return errors, None


def load_spec_file(path: Path) -> tuple[CellSpec | None, list[str]]:
    """A cell spec file as load_cell reads it, with every top-level field's error."""
    try:
        data = read_mapping(path)
    except ConfigError as exc:
        return None, [str(exc)]
    errors, spec = every_error(data, lambda d: from_mapping(d, CellSpec, str(path)))
    return spec, errors  # type: ignore[return-value]


def _valid_part(spec_path: Path, out: Path) -> Path | None:
    """The cell spec without its bad top-level fields, written to ``out`` (None if it cannot be read)."""
    try:
        data = read_mapping(spec_path)
    except ConfigError:
        return None
    errors, _ = every_error(data, lambda d: from_mapping(d, CellSpec, str(spec_path)))
    bad = {top_key(e) for e in errors}
    out.write_text(yaml.safe_dump({k: v for k, v in data.items() if k not in bad}))
    return out


def load_service_file(path: Path, kind: type, cell_name: str | None) -> tuple[Any, list[str], bool]:
    """A service's YAML as the service loads it (with its cell spec), with every top-level field's error.

    Returns (the config or None, the messages, whether its cell spec was unusable). The first attempt
    is the service's own loader on the file; later ones drop the fields already reported, in a copy
    whose ``cell:`` names the same spec (or, if the spec has errors, the spec's usable part: then only
    errors about this file's own fields are kept), and the messages name the original files. The
    spec's own errors are not repeated here: the spec is checked on its own.
    """
    try:
        data = read_mapping(path)
    except ConfigError as exc:
        return None, [str(exc)], False
    holder = issubclass(kind, CellConfig)
    ref = data.get("cell", CELL_FILE)
    spec_path = cell_path(path, ref) if holder and isinstance(ref, str) and ref else None
    try:
        return load_service(path, kind, cell_name), [], False
    except ConfigError as exc:
        first = str(exc)

    def spec_error(message: str) -> bool:
        return spec_path is not None and message.startswith(f"{spec_path}:")

    with tempfile.TemporaryDirectory(prefix="hrc-check-") as tmp:
        copy = Path(tmp) / path.name
        state: dict[str, Any] = {"cell_name": cell_name, "spec": spec_path, "blocked": False}

        def relax(message: str) -> bool:
            """Report another cell's spec once, then go on as if started for the spec's own cell; a
            spec with errors once, then go on with its usable part."""
            if "$.cell.name" in message and state["cell_name"] is not None:
                state["cell_name"] = None
                return True
            if spec_error(message) and not state["blocked"] and spec_path is not None:
                state["blocked"] = True
                state["spec"] = _valid_part(spec_path, Path(tmp) / f"usable-{spec_path.name}")
                return state["spec"] is not None
            return False

        def load(d: dict[str, Any]) -> object:
            d = dict(d)
            used = state["spec"]
            if used is not None:
                d["cell"] = str(used.resolve())
            copy.write_text(yaml.safe_dump(d))
            try:
                return load_service(copy, kind, state["cell_name"])
            except ConfigError as exc:
                text = str(exc).replace(str(copy), str(path))
                if used is not None and spec_path is not None:
                    text = text.replace(str(used.resolve()), str(spec_path))
                raise ConfigError(text) from None

        key = top_key(first)
        rest = dict(data)
        if key is not None and key != "cell" and key in data:
            del rest[key]
        elif not relax(first):
            return None, [first] if not spec_error(first) else [], state["blocked"]
        more, _ = every_error(rest, load, relax)
    own = [k for k in data if k != "cell"]

    def keep(message: str) -> bool:
        if spec_error(message):
            return False
        return not state["blocked"] or top_key(message) in own or "$.cell.name" in message

    return None, [m for m in (first, *more) if keep(m)], state["blocked"]


# -- compose ----------------------------------------------------------------------------------------
_VAR = re.compile(r"\$\$|\$\{([A-Za-z_][A-Za-z0-9_]*)(?:(:?[-?+])([^}]*))?\}|\$([A-Za-z_][A-Za-z0-9_]*)")


def interpolate(text: str, env: Mapping[str, str], missing: dict[str, str]) -> str:
    """Compose's variable interpolation; a required variable that is unset goes into ``missing``."""
    def sub(m: re.Match[str]) -> str:
        if m.group(0) == "$$":
            return "$"
        name = m.group(1) or m.group(4)
        op, arg = m.group(2), m.group(3) or ""
        value = env.get(name)
        empty = value is None or (op is not None and op.startswith(":") and value == "")
        if op in (":-", "-"):
            return arg if empty else value  # type: ignore[return-value]
        if op in (":?", "?"):
            if empty:
                missing.setdefault(name, arg or f"{name} is required")
                return f"<{name}>"
            return value  # type: ignore[return-value]
        if op in (":+", "+"):
            return "" if empty else arg
        return value or ""

    return _VAR.sub(sub, text)


def read_env_file(path: Path) -> dict[str, str]:
    """A compose env file: KEY=VALUE lines, # comments; raises ConfigError if unreadable."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror or exc}") from None
    out = {}
    for line in lines:
        line = line.strip()
        if line and not line.startswith("#") and "=" in line:
            k, _, v = line.partition("=")
            out[k.strip()] = v.strip().strip("'\"")
    return out


@dataclass(frozen=True)
class Mount:
    """One volume of a compose service: a host folder (bind) or a named volume."""

    target: str
    source: Path | None  # None: a named volume
    volume: str = ""


def mounts_of(svc: dict[str, Any], base: Path, expand: Callable[[str], str]) -> list[Mount]:
    """The service's mounts, longest target first (so the most specific one resolves a path)."""
    out = []
    for v in svc.get("volumes") or []:
        if isinstance(v, str):
            parts = expand(v).split(":")
            if len(parts) < 2:
                continue
            src, target = parts[0], parts[1]
            kind = "bind" if src.startswith(("/", ".", "~")) else "volume"
        elif isinstance(v, dict):
            src, target = expand(str(v.get("source", ""))), expand(str(v.get("target", "")))
            kind = str(v.get("type", "volume"))
        else:
            continue
        if kind == "bind":
            host = Path(src).expanduser()
            out.append(Mount(target.rstrip("/"), host if host.is_absolute() else base / host))
        else:
            out.append(Mount(target.rstrip("/"), None, src))
    return sorted(out, key=lambda m: -len(m.target))


@dataclass(frozen=True)
class Resolved:
    """Where a path one process names is on this host; or why it cannot be followed."""

    host: Path | None
    volume: str = ""  # inside this named volume: not on the host
    unmounted: bool = False  # an absolute container path under no mount


Resolver = Callable[[str], Resolved]


def container_resolver(mounts: list[Mount]) -> Resolver:
    """Paths as a container sees them, through its mounts."""
    def resolve(p: str) -> Resolved:
        for m in mounts:
            if p == m.target or p.startswith(m.target + "/"):
                rel = p[len(m.target):].lstrip("/")
                if m.source is None:
                    return Resolved(None, volume=m.volume)
                return Resolved(m.source / rel if rel else m.source)
        return Resolved(None, unmounted=True) if p.startswith("/") else Resolved(Path(p))
    return resolve


def host_resolver(p: str) -> Resolved:
    """Paths as a process on this host sees them (an ``hrc up`` run)."""
    return Resolved(Path(p))


def options(argv: list[str]) -> dict[str, list[str]]:
    """``--flag value`` pairs of a command line (repeatable flags keep every value)."""
    out: dict[str, list[str]] = {}
    for i, a in enumerate(argv):
        if a.startswith("--") and "=" in a:
            k, _, v = a.partition("=")
            out.setdefault(k, []).append(v)
        elif a.startswith("--") and i + 1 < len(argv) and not argv[i + 1].startswith("--"):
            out.setdefault(a, []).append(argv[i + 1])
    return out


def _first(opts: dict[str, list[str]], key: str) -> str | None:
    vals = opts.get(key)
    return vals[0] if vals else None


# -- zenoh ------------------------------------------------------------------------------------------
_RUST_AT = re.compile(r"\s+at \S+\.rs:\d+\.?$")
_JSON_MSG = re.compile(r'msg: "((?:[^"\\]|\\.)*)".*?line: (\d+), column: (\d+)', re.DOTALL)
_JSON5_POS = re.compile(r"-->\s*(\d+):(\d+).*?=\s*(.+)$", re.DOTALL)


def zenoh_error(exc: Exception) -> str:
    """Zenoh's config error as one line: position and reason, without the Rust source location."""
    text = _RUST_AT.sub("", str(exc).strip())
    if m := _JSON_MSG.search(text):
        return f"line {m.group(2)}, column {m.group(3)}: {m.group(1)}"
    if m := _JSON5_POS.search(text):
        return f"line {m.group(1)}, column {m.group(2)}: {m.group(3).strip()}"
    return " ".join(text.split())


@dataclass(frozen=True)
class ZenohNode:
    """What one Zenoh config says about its node."""

    path: Path
    identity: str
    mode: str
    connect: tuple[str, ...]
    listen: tuple[str, ...]
    user: str | None
    password: str | None
    dictionary: Path | None  # the dictionary file on this host, if it could be followed


def _get(conf: zenoh.Config, key: str) -> Any:
    try:
        return json.loads(conf.get_json(key))
    except (zenoh.ZError, ValueError):
        return None


def _endpoints(value: Any) -> tuple[str, ...]:
    if isinstance(value, list):
        return tuple(str(v) for v in value)
    if isinstance(value, dict):  # mode-dependent lists
        return tuple(str(v) for vs in value.values() if isinstance(vs, list) for v in vs)
    return ()


def check_zenoh(path: Path, shown: str, expected: str | None, resolve: Resolver, report: Report,
                absent_dirs: dict[Path, set[str]]) -> ZenohNode | None:
    """One node's Zenoh config: it parses, names its own identity, the files it names exist.

    ``expected``: the identity it must have (a service's name, ``router``); None for a tool, which
    must be a client identity. A certificate folder that does not exist at all is counted in
    ``absent_dirs`` (a note, not an error: the PKI is never shipped); a file missing from a folder
    that exists is an error.
    """
    if not path.is_file():
        report.add("error", shown, f"{path} does not exist")
        return None
    try:
        conf = zenoh.Config.from_file(str(path))
    except zenoh.ZError as exc:
        report.add("error", str(path), f"not a usable Zenoh config: {zenoh_error(exc)}")
        return None
    where = str(path)
    mode = _get(conf, "mode") or "peer"
    user = _get(conf, "transport/auth/usrpwd/user")
    password = _get(conf, "transport/auth/usrpwd/password")
    identity = expected or user or ""
    if expected == zenohcfg.ROUTER:
        if mode != "router":
            report.add("error", where, f"mode {mode!r}: the router's config must be in router mode")
    elif expected is not None and user != expected:
        report.add("error", where, f"transport.auth.usrpwd.user is {user!r}, not {expected!r}: "
                                   f"{expected} would authenticate as another identity")
    elif expected is None and user not in zenohcfg.CLIENTS:
        report.add("error", where, f"transport.auth.usrpwd.user is {user!r}: a tool runs as one of "
                                   f"{', '.join(zenohcfg.CLIENTS)}")
    tls = _get(conf, "transport/link/tls") or {}
    for key in TLS_FILES:
        value = tls.get(key) if isinstance(tls, dict) else None
        if value is None:
            continue
        own = identity if key in CLIENT_TLS_FILES else zenohcfg.server_cn(identity) \
            if key in SERVER_TLS_FILES else None
        if own and identity and Path(str(value)).stem != own:
            report.add("error", where, f"transport.link.tls.{key} {value}: not {identity}'s own "
                                       f"({own}{Path(str(value)).suffix})")
        _check_named_file(str(value), f"transport.link.tls.{key}", where, resolve, report, absent_dirs)
    acl = _get(conf, "access_control/enabled")
    if (expected == zenohcfg.ROUTER or expected in SERVICES) and acl is not True:
        report.add("error", where, "access_control.enabled is not true: this node would accept what any "
                                   "authenticated peer sends (docs/DEPLOY.md, security model)")
    dictionary = None
    dict_file = _get(conf, "transport/auth/usrpwd/dictionary_file")
    if dict_file is not None:
        dictionary = _check_named_file(str(dict_file), "transport.auth.usrpwd.dictionary_file", where,
                                       resolve, report, absent_dirs, certificate=False)
    return ZenohNode(path=path, identity=identity, mode=str(mode),
                     connect=_endpoints(_get(conf, "connect/endpoints")),
                     listen=_endpoints(_get(conf, "listen/endpoints")), user=user, password=password,
                     dictionary=dictionary)


def _check_named_file(value: str, key: str, where: str, resolve: Resolver, report: Report,
                      absent_dirs: dict[Path, set[str]], certificate: bool = True) -> Path | None:
    """A file a config names: on this host (the path), or why it could not be checked."""
    r = resolve(value)
    if r.unmounted:
        report.add("error", where, f"{key} {value}: not under any folder the container mounts")
        return None
    if r.host is None:
        report.add("note", where, f"{key} {value}: inside volume {r.volume!r}, not checked")
        return None
    if r.host.is_file():
        return r.host
    if certificate and not r.host.parent.exists():
        absent_dirs.setdefault(r.host.parent, set()).add(r.host.name)
        return None
    report.add("error", where, f"{key} {value}: {r.host} does not exist")
    return None


def read_dictionary(path: Path) -> dict[str, str]:
    """A usrpwd dictionary: ``user:password`` lines."""
    out = {}
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeError):
        return out
    for line in lines:
        user, sep, pw = line.partition(":")
        if sep:
            out[user.strip()] = pw.strip()
    return out


def check_credentials(nodes: list[ZenohNode], report: Report) -> None:
    """Every identity's password is in the router's dictionary; every service's in the services' one."""
    router_dicts = {n.dictionary for n in nodes if n.identity == zenohcfg.ROUTER and n.dictionary}
    service_dicts = {n.dictionary for n in nodes if n.identity in SERVICES and n.dictionary}
    for n in nodes:
        if not n.user or n.password is None:
            continue
        targets = sorted(router_dicts | (service_dicts if n.identity in SERVICES else set()))
        for d in targets:
            entries = read_dictionary(d)
            if n.user not in entries:
                report.add("error", str(d), f"no entry for {n.user} (whom {n.path} authenticates as): a "
                                            "node with this dictionary refuses its links")
            elif entries[n.user] != n.password:
                report.add("error", str(d), f"the password for {n.user} is not the one {n.path} gives: a "
                                            "node with this dictionary refuses its links")


# -- the services -----------------------------------------------------------------------------------
@dataclass
class Loaded:
    """What was loaded for one process: its config, its cell spec, its Zenoh node."""

    config: Any = None
    spec: CellSpec | None = None
    node: ZenohNode | None = None


def service_settings(service: str, loaded: Loaded, opts: dict[str, list[str]]) -> list[tuple[str, str]]:
    """The key settings of a service that would start (what an integrator checks first)."""
    out: list[tuple[str, str]] = []
    spec = loaded.spec
    cfg = loaded.config
    if spec is not None:
        out += [("cell", spec.name),
                ("cycle", f"{spec.cycle.cycle_s * 1000:g} ms (IPOC +{spec.cycle.ipoc_per_cycle})"),
                ("payload", f"{spec.payload.mass:g} kg" if spec.payload else "none"),
                ("walls", "yes" if spec.walls else "none")]
    elif cfg is not None:
        out.append(("cell", _first(opts, "--cell") or DEFAULT_CELL))
    if service == "controller" and cfg is not None:
        out.append(("model", cfg.model.model))
    if service == "robot_gw" and cfg is not None:
        out.append(("rsi_bind", _first(opts, "--rsi-bind") or cfg.rsi_bind))
    if service == "sensor_gw" and cfg is not None:
        out.append(("sensor", _first(opts, "--sensor") or cfg.sensor_host))
    if service == "recorder" and cfg is not None:
        out.append(("output_dir", cfg.output_dir))
    return out


def node_settings(node: ZenohNode | None, opts: dict[str, list[str]]) -> list[tuple[str, str]]:
    """Identity and endpoints (the command's --connect/--listen replace the file's)."""
    if node is None:
        return []
    mode = _first(opts, "--mode") or node.mode
    connect = opts.get("--connect") or list(node.connect)
    listen = (opts.get("--listen") or list(node.listen)) if mode != "client" else []  # a client: nowhere
    out = [("identity", node.identity or "?"), ("mode", mode)]
    if connect:
        out.append(("connect", " ".join(connect)))
    if listen:
        out.append(("listen", " ".join(listen)))
    return out


class Checker:
    """Walks one DIR; every finding goes into one Report."""

    def __init__(self, root: Path, env: Mapping[str, str], dotenv: bool = True) -> None:
        self.root = root
        self.env = env
        self.dotenv = dotenv  # read a compose file's .env (docker compose does, unless --env-file)
        self.compose = False  # a deployment of compose files (else an hrc up run directory)
        self.report = Report(root=str(root))
        self.absent_dirs: dict[Path, set[str]] = {}
        self.nodes: dict[tuple[Path, str | None], ZenohNode | None] = {}
        self.specs: dict[str, tuple[str, CellSpec]] = {}  # who -> (spec file, spec)
        self._spec_cache: dict[Path, CellSpec | None] = {}
        self._config_cache: dict[tuple[Path, str, str | None], Loaded] = {}

    # each file once, however many processes name it
    def spec(self, path: Path) -> CellSpec | None:
        """A cell spec file, every error reported once."""
        key = path.resolve()
        if key not in self._spec_cache:
            spec, errors = load_spec_file(path)
            for e in errors:
                self.report.add("error", "", e)
            self._spec_cache[key] = spec
        return self._spec_cache[key]

    def service_config(self, service: str, path: Path, cell_name: str | None) -> Loaded:
        """A service's YAML with its cell spec, every error reported once."""
        key = (path.resolve(), service, cell_name)
        if key in self._config_cache:
            return self._config_cache[key]
        loaded = Loaded()
        kind = CONFIG_TYPES[service]
        try:
            ref = read_mapping(path).get("cell", CELL_FILE)
        except ConfigError:
            ref = None
        spec_path = cell_path(path, ref) if isinstance(ref, str) and ref else None
        is_holder = issubclass(kind, CellConfig)
        if is_holder and spec_path is not None:
            self.spec(spec_path)
        cfg, errors, blocked = load_service_file(path, kind, cell_name)
        for e in errors:
            self.report.add("error", "", e)
        if blocked and spec_path is not None and self._spec_cache.get(spec_path.resolve()) is None:
            readable = spec_path.is_file()
            self.report.add("note", str(path), (
                f"checked against the usable part of the cell spec it names ({spec_path}), which has "
                "errors of its own") if readable else
                f"its own fields not checked: the cell spec it names ({spec_path}) cannot be read")
        loaded.config = cfg
        if cfg is not None and is_holder:
            loaded.spec = cfg.cell
            self.specs[f"{service} ({path})"] = (str(spec_path), cfg.cell)
        if service == "recorder" and cfg is not None and cfg.scene_from:
            _scene, warning = scene_for(cfg.scene_from, path)
            if warning:
                self.report.add("note", str(path), f"$.scene_from: {warning}")
            else:
                scene_path = cell_path(path, cfg.scene_from)
                spec = self.spec(scene_path)
                if spec is not None:
                    loaded.spec = spec
                    self.specs[f"recorder's scene ({path})"] = (str(scene_path), spec)
        self._config_cache[key] = loaded
        return loaded

    def zenoh(self, path: Path, shown: str, expected: str | None, resolve: Resolver) -> ZenohNode | None:
        """A Zenoh config, checked once per file and identity it is used as."""
        key = (path.resolve(), expected)
        if key not in self.nodes:
            self.nodes[key] = check_zenoh(path, shown, expected, resolve, self.report, self.absent_dirs)
        return self.nodes[key]

    def rsi_config(self, value: str, where: str, resolve: Resolver, rsi_bind: str | None,
                   allow_holdon: bool) -> None:
        """robot_gw's RSI_EthernetConfig.xml: robot_gw's own parser, and the address it names (if known)."""
        r = resolve(value)
        if r.host is None:
            self.report.add("error" if r.unmounted else "note", where,
                            f"rsi_config {value}: " + ("not under any mounted folder" if r.unmounted
                                                       else f"inside volume {r.volume!r}, not checked"))
            return
        try:
            rc = parse_rsi_config(r.host.read_bytes(), allow_holdon=allow_holdon)
        except OSError as exc:
            self.report.add("error", where, f"rsi_config {value}: {r.host}: {exc.strerror or exc}")
            return
        except ValueError as exc:
            self.report.add("error", where, f"rsi_config {value}: {exc}")
            return
        if rsi_bind is None:
            return
        host, _, port = rsi_bind.rpartition(":")
        if rc.port is not None and port.isdigit() and rc.port != int(port):
            self.report.add("error", where, f"rsi_config {value}: PORT {rc.port}, but robot_gw listens on "
                                            f"{rsi_bind}: the robot would send where nobody answers")
        if rc.ip and host not in ("0.0.0.0", rc.ip) and not host.startswith("<"):
            self.report.add("error", where, f"rsi_config {value}: IP_NUMBER {rc.ip}, but robot_gw listens on "
                                            f"{rsi_bind}")

    def process(self, source: str, name: str, argv: list[str], resolve: Resolver, image: str,
                start: bool, where: str | None = None) -> None:
        """One command line (a compose command or healthcheck, or a run's service): its files, its start."""
        opts = options(argv)
        where = where or f"{source}: services.{name}"
        module = argv[2] if argv[:2] == ["python", "-m"] and len(argv) > 2 else ""
        settings: list[tuple[str, str]] = []

        def named(flag: str) -> Path | None:
            value = _first(opts, flag)
            if value is None:
                return None
            r = resolve(value)
            if r.unmounted:
                self.report.add("error", where, f"{flag} {value}: not under any folder the container mounts")
            elif r.host is None:
                self.report.add("note", where, f"{flag} {value}: inside volume {r.volume!r}, not checked")
            elif not r.host.is_file():
                self.report.add("error", where, f"{flag} {value}: {r.host} does not exist")
            else:
                return r.host
            return None

        if module.startswith("services.") and module[9:] in CONFIG_TYPES:
            service = module[9:]
            loaded = Loaded()
            cell_name = _first(opts, "--cell") or DEFAULT_CELL
            path = named("--config")
            if path is not None:
                loaded = self.service_config(service, path, cell_name)
            elif _first(opts, "--config") is None:
                self.report.add("note", where, "no --config: the service runs on its defaults")
            zpath = named("--zenoh")
            if zpath is not None:
                loaded.node = self.zenoh(zpath, where, service, resolve)
            if service == "robot_gw" and loaded.config is not None:
                value = _first(opts, "--rsi-config") or loaded.config.rsi_config
                # hrc up gives robot_gw its own --rsi-bind: in a run directory the config's is not the one
                bind = _first(opts, "--rsi-bind") or (loaded.config.rsi_bind if self.compose else None)
                if value:
                    self.rsi_config(value, where, resolve, bind, loaded.config.allow_holdon)
            settings = service_settings(service, loaded, opts) + node_settings(loaded.node, opts)
            what = service
        elif image.startswith("eclipse/zenoh"):
            zpath = named("--config")
            node = self.zenoh(zpath, where, zenohcfg.ROUTER, resolve) if zpath is not None else None
            settings = node_settings(node, opts)
            what = "zenoh router"
        elif module.startswith("hrc"):
            zpath = named("--zenoh")
            node = self.zenoh(zpath, where, None, resolve) if zpath is not None else None
            scene = named("--scene")
            if scene is not None:
                spec = self.spec(scene)
                if spec is not None:
                    self.specs[f"{name} --scene ({scene})"] = (str(scene), spec)
                cell_name = _first(opts, "--cell") or DEFAULT_CELL
                if spec is not None and spec.name != cell_name:
                    self.report.add("error", where, f"--scene {_first(opts, '--scene')}: the cell spec is "
                                                    f"for cell "
                                                    f"{spec.name!r}, this command for --cell {cell_name!r}")
            sub = argv[3] if module == "hrc" and len(argv) > 3 else ""
            what = " ".join(x for x in (module, sub) if x)
            cell = [("cell", v) for v in opts.get("--cell", [])[:1]]
            settings = [*cell, *node_settings(node, opts)]
        else:
            what = " ".join(argv[:3]) if argv else "the image's own command"
        if start:
            self.report.starts.append(Start(source, name, (("runs", what), *settings)))

    def compose_file(self, path: Path) -> None:
        """Every service of one compose file: its commands, healthchecks and the files they name."""
        try:
            doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeError) as exc:
            self.report.add("error", str(path), f"cannot read: {getattr(exc, 'strerror', None) or exc}")
            return
        except yaml.YAMLError as exc:
            self.report.add("error", str(path), f"not valid YAML: {' '.join(str(exc).split())}")
            return
        services = doc.get("services") if isinstance(doc, dict) else None
        if not isinstance(services, dict):
            self.report.add("error", str(path), "services: no services mapping: not a compose file")
            return
        env = dict(self.env)
        dotenv = path.parent / ".env"
        if self.dotenv and dotenv.is_file():
            try:
                env = {**read_env_file(dotenv), **env}
            except ConfigError as exc:
                self.report.add("error", str(dotenv), str(exc))
        missing: dict[str, str] = {}

        def expand(s: str) -> str:
            return interpolate(s, env, missing)

        for name, svc in services.items():
            where = f"{path}: services.{name}"
            if not isinstance(svc, dict):
                self.report.add("error", where, "not a mapping")
                continue
            try:
                self.compose_service(path, str(name), svc, expand)
            except ValueError as exc:  # a shape compose itself refuses (a list that is not one, ...)
                self.report.add("error", where, str(exc))
        for var, message in sorted(missing.items()):
            self.report.add("note", str(path), f"{var} is not set: {message}")

    def compose_service(self, path: Path, name: str, svc: dict[str, Any],
                        expand: Callable[[str], str]) -> None:
        """One compose service: its command (a start) and its healthcheck (checked, not a start)."""
        volumes = svc.get("volumes") or []
        if not isinstance(volumes, list):
            raise ValueError(f"volumes: expected a list, got {type(volumes).__name__}")
        resolve = container_resolver(mounts_of({"volumes": volumes}, path.parent, expand))
        image = expand(str(svc.get("image", "")))
        command = svc.get("command")
        if isinstance(command, str):
            try:
                argv = shlex.split(expand(command))
            except ValueError as exc:
                raise ValueError(f"command: {exc}") from None
        elif isinstance(command, list):
            argv = [expand(str(a)) for a in command]
        elif command is None:
            argv = []
        else:
            raise ValueError(f"command: expected a string or a list, got {type(command).__name__}")
        profiles = svc.get("profiles") or []
        if not isinstance(profiles, list):
            raise ValueError(f"profiles: expected a list, got {type(profiles).__name__}")
        source = f"{path}" + (f" (profile {', '.join(map(str, profiles))})" if profiles else "")
        self.process(source, name, argv, resolve, image, start=True)
        health = svc.get("healthcheck") or {}
        if not isinstance(health, dict):
            raise ValueError(f"healthcheck: expected a mapping, got {type(health).__name__}")
        test = health.get("test")
        if isinstance(test, list) and test and test[0] == "CMD":
            self.process(f"{path}", f"{name}.healthcheck", [expand(str(a)) for a in test[1:]], resolve,
                         image, start=False)

    def run_dir(self) -> None:
        """An ``hrc up`` run (or a bare config folder): the services' YAMLs and zenoh/ side by side."""
        zdir = self.root / ZENOH_DIR
        nodes: dict[str, ZenohNode | None] = {}
        if zdir.is_dir():
            for ident in (*RUN_DIR_ZENOH, zenohcfg.OPERATOR):
                p = zdir / f"{ident}.json5"
                if ident in SERVICES or (ident == zenohcfg.OPERATOR and not p.exists()):
                    continue  # a service's: checked with the service
                expected = None if ident in zenohcfg.CLIENTS else ident
                nodes[ident] = self.zenoh(p, str(zdir), expected, host_resolver)
        else:
            self.report.add("note", str(self.root),
                            f"no {ZENOH_DIR}/ folder: the Zenoh configs were not checked")
        self.report.add("note", str(self.root), "the endpoints, rsi_bind and sensor shown are the files'; "
                                                "hrc up gives its own on each command line")
        spec_file = self.root / CELL_FILE
        if not spec_file.is_file():
            self.report.add("error", str(self.root), f"no {CELL_FILE}: the cell spec every service names")
        if zenohcfg.ROUTER in nodes:
            self.report.starts.append(Start(str(self.root), zenohcfg.ROUTER,
                                            (("runs", "zenoh router"),
                                             *node_settings(nodes[zenohcfg.ROUTER], {}))))
        spec = self.spec(spec_file) if spec_file.is_file() else None
        for s in SERVICES:
            path = self.root / f"{s}.yaml"
            if not path.is_file():
                self.report.add("error", str(self.root), f"no {s}.yaml")
                continue
            argv = ["python", "-m", f"services.{s}", "--config", str(path)]  # as hrc up starts it
            argv += ["--cell", spec.name] if spec is not None else []
            argv += ["--zenoh", str(zdir / f"{s}.json5")] if zdir.is_dir() else []
            self.process(str(self.root), s, argv, host_resolver, "", start=True, where=f"{self.root}: {s}")

    def one_spec(self) -> None:
        """Every service of the deployment holds the same cell spec (two hosts run one spec)."""
        seen = list(self.specs.items())
        for who, (path, spec) in seen[1:]:
            first_who, (first_path, first) = seen[0]
            if spec != first:
                a, b = msgspec.to_builtins(first), msgspec.to_builtins(spec)
                diff = next((k for k in a if a.get(k) != b.get(k)), "?")
                self.report.add("error", path, f"{who} runs another cell spec than {first_who} "
                                               f"({first_path}): they differ in {diff}; every service of a "
                                               "cell runs one spec")

    def check(self) -> Report:
        """Walk the folder."""
        root = self.root
        if not root.is_dir():
            self.report.add("error", str(root), "not a folder" if root.exists() else "does not exist")
            return self.report
        composes = sorted(p for p in root.iterdir() if p.is_file() and COMPOSE_NAME.match(p.name))
        if composes:
            self.compose = True
            for p in composes:
                self.compose_file(p)
        elif any((root / f"{s}.yaml").exists() for s in SERVICES) or (root / CELL_FILE).exists():
            self.run_dir()
        else:
            self.report.add("error", str(root), "no deployment here: no compose file (docker-compose.yml, "
                                                "compose.*.yml) and no service config (<service>.yaml, "
                                                "cell.yaml)")
            return self.report
        self.one_spec()
        nodes = {n.path: n for n in self.nodes.values() if n is not None}  # one per file
        check_credentials(list(nodes.values()), self.report)
        for d, names in sorted(self.absent_dirs.items()):
            self.report.add("note", str(d), f"does not exist: {len(names)} certificate and key files not "
                                            "checked (make them with deploy/make-dev-certs.sh, or mount your "
                                            "PKI there)")
        return self.report


def check(root: Path, env: Mapping[str, str] | None = None, dotenv: bool = True) -> Report:
    """Load every config of the deployment in ``root`` without starting anything; report what was found.

    ``env``: the compose variables (the shell's environment and any env files); ``dotenv``: also read
    a compose file's .env beside it, as docker compose does when no --env-file is given.
    """
    return Checker(root, env if env is not None else {}, dotenv).check()


def render(report: Report) -> str:
    """The report as text: what would start (or every error), the notes, one verdict line."""
    lines: list[str] = []
    errors = report.errors
    if not errors:
        lines.append(f"{PROG} {report.root}: what would start")
        source = None
        width = max((len(s.name) for s in report.starts), default=0)
        for s in report.starts:
            if s.source != source:
                lines.append(s.source)
                source = s.source
            lines.append(f"  {s.name:<{width}}  " + "; ".join(f"{k} {v}" for k, v in s.settings))
    lines += sorted(f.line() for f in errors)  # grouped by file
    lines += sorted(f.line() for f in report.findings if f.level == "note")
    notes = len(report.findings) - len(errors)
    tail = f" ({notes} note{'s' if notes != 1 else ''})" if notes else ""
    if errors:
        lines.append(f"{PROG}: {report.root}: {len(errors)} error{'s' if len(errors) != 1 else ''}{tail}: "
                     "it would not start as written")
    else:
        lines.append(f"{PROG}: {report.root}: {len(report.starts)} processes would start, no errors{tail}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Check, print, exit 0 (would start) or 2 (would not)."""
    import os

    env: dict[str, str] = {}
    try:
        for f in args.env_file or []:
            env.update(read_env_file(Path(f)))
    except ConfigError as exc:
        print(f"{PROG}: --env-file: {exc}")
        return EXIT_REFUSED
    env.update(os.environ)
    report = check(Path(args.dir), env, dotenv=not args.env_file)
    print(render(report))
    return EXIT_REFUSED if report.errors else EXIT_OK


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``hrc check`` to the umbrella command."""
    p = sub.add_parser("check", help="load every config of a deployment without starting it",
                       description=__doc__.splitlines()[0])
    p.add_argument("dir", metavar="DIR",
                   help="a deployment's folder (e.g. deploy/) or an hrc up run directory")
    p.add_argument("--env-file", action="append", metavar="FILE",
                   help="compose variables (as docker compose --env-file; the shell's environment wins)")
    p.set_defaults(func=run)
