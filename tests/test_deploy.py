"""The deployment files: compose files valid against the compose specification, every command they run
answers --help and knows its options, every mounted config exists and passes the project's own
validation, the shipped Zenoh configs are the generator's output, the image is built as promised.
"""

from __future__ import annotations

import fnmatch
import importlib.metadata
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import msgspec
import pytest
import yaml
import zenoh

from common.cell import load_cell, load_service
from common.messages import SERVICES
from hrc import zenohcfg
from services.controller.config import ControllerConfig
from services.recorder.config import RecorderConfig
from services.robot_gw.config import RobotGwConfig
from services.safety_walls.config import SafetyConfig
from services.sensor_gw.config import SensorGwConfig
from tests.conftest import REPO, SHARED
from tests.procs import env

DEPLOY = REPO / "deploy"
COMPOSE_FILES = sorted([DEPLOY / "docker-compose.yml", *DEPLOY.glob("compose.*.yml")])
OVERRIDES = sorted((DEPLOY / "overrides").glob("*.yml"))  # for hosts that lack something (docs/DEPLOY.md)
# CI's copy beside the checkout; HRC_COMPOSE_SCHEMA points elsewhere (e.g. a downloaded compose-spec.json)
COMPOSE_SCHEMA = Path(os.environ.get("HRC_COMPOSE_SCHEMA", SHARED / "schemas" / "compose-spec.json"))
CONFIG_TYPES = {"sensor_gw": SensorGwConfig, "controller": ControllerConfig, "safety_walls": SafetyConfig,
                "robot_gw": RobotGwConfig, "recorder": RecorderConfig}
MOUNTS = {"/etc/hrc/zenoh": DEPLOY / "zenoh", "/etc/hrc/config": DEPLOY / "config"}
_VAR = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)(?::?([-?])([^}]*))?\}")


def interpolate(text: str) -> str:
    """Compose variable interpolation with every variable unset: ${X:-default} gives the default,
    ${X:?message} (required) a placeholder address."""
    def sub(m: re.Match) -> str:
        kind, arg = m.group(2), m.group(3)
        if kind == "-":
            return arg
        return "192.0.2.1"  # TEST-NET-1: a required address the user must set

    return _VAR.sub(sub, text)


class ComposeLoader(yaml.SafeLoader):
    """YAML as Compose reads it: an override's ``!reset`` / ``!override`` tags load as their value."""


for _tag in ("!reset", "!override"):
    ComposeLoader.add_constructor(_tag, lambda loader, node: (
        loader.construct_mapping(node) if isinstance(node, yaml.MappingNode)
        else loader.construct_sequence(node) if isinstance(node, yaml.SequenceNode)
        else loader.construct_scalar(node)))


def compose(path: Path) -> dict:
    return yaml.load(path.read_text(), Loader=ComposeLoader)  # a SafeLoader subclass


def our_commands() -> list[tuple[str, list[str]]]:
    """(where, argv) of every command our image runs: service commands and healthchecks."""
    out = []
    for path in [*COMPOSE_FILES, *OVERRIDES]:
        for name, svc in compose(path)["services"].items():
            if not str(svc.get("image", "")).startswith("${HRC_IMAGE") or "command" not in svc:
                continue
            out.append((f"{path.name}:{name}", [interpolate(a) for a in svc["command"]]))
            test = svc.get("healthcheck", {}).get("test")
            if test:
                assert test[0] == "CMD", f"{path.name}:{name}: healthcheck must be an exec form"
                out.append((f"{path.name}:{name}:healthcheck", [interpolate(a) for a in test[1:]]))
    return out


def test_there_are_three_layouts() -> None:
    names = {p.name for p in COMPOSE_FILES}
    assert names == {"docker-compose.yml", "compose.safety-host.yml", "compose.monitor-host.yml"}


@pytest.mark.parametrize("path", [*COMPOSE_FILES, *OVERRIDES], ids=lambda p: p.name)
def test_compose_file_validates_against_the_compose_specification(path: Path) -> None:
    if not COMPOSE_SCHEMA.exists():
        pytest.skip(f"the compose specification's JSON schema is not here ({COMPOSE_SCHEMA}): it lives in "
                    "../shared/schemas beside CI's checkout, not in a user's clone")
    import jsonschema

    schema = json.loads(COMPOSE_SCHEMA.read_text())
    validator = jsonschema.validators.validator_for(schema)(schema)
    doc = compose(path)
    errors = [f"{'/'.join(map(str, e.absolute_path))}: {e.message}" for e in validator.iter_errors(doc)]
    assert errors == []
    # and the validator does refuse a broken file (a misspelt key in a service)
    broken = json.loads(json.dumps(doc))
    next(iter(broken["services"].values()))["restrat"] = "always"
    assert list(validator.iter_errors(broken))


def test_every_command_exists_answers_help_and_knows_its_options() -> None:
    seen = set()
    for where, argv in our_commands():
        assert argv[:2] == ["python", "-m"], f"{where}: run as python -m <module>"
        module = argv[2]
        sub = [argv[3]] if module == "hrc" else []
        key = (module, *sub)
        res = subprocess.run([sys.executable, "-m", module, *sub, "--help"], cwd=REPO, env=env(),
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 0, f"{where}: {' '.join(key)} --help failed: {res.stderr}"
        for opt in (a for a in argv[3:] if a.startswith("--")):
            assert opt in res.stdout, f"{where}: {' '.join(key)} has no option {opt}"
        seen.add(key)
    assert {("services." + s,) for s in SERVICES} <= seen
    assert ("hrc.tools.health",) in seen and ("sim.cell",) in seen and ("hrc", "monitor") in seen
    assert ("hrc.cell.router",) in seen and ("hrc.cell.probe",) in seen  # the router from our image


def test_the_no_rtprio_overrides_reset_every_rtprio_limit_and_keep_only_sys_nice() -> None:
    """Each override names exactly the services of its file that ask for an rtprio limit, resets
    their ulimits, and leaves them uid 0 with every capability but SYS_NICE dropped."""
    for base, override in ((DEPLOY / "docker-compose.yml", "no-rtprio.yml"),
                           (DEPLOY / "compose.safety-host.yml", "no-rtprio.safety-host.yml")):
        asks = {n for n, s in compose(base)["services"].items() if "rtprio" in s.get("ulimits", {})}
        assert asks, f"{base.name}: no service asks for an rtprio limit"
        text = (DEPLOY / "overrides" / override).read_text()
        over = compose(DEPLOY / "overrides" / override)["services"]
        assert set(over) == asks, override
        assert text.count("ulimits: !reset {}") == len(asks), override
        for name, svc in over.items():
            assert svc["user"] == "0:0" and svc["cap_drop"] == ["ALL"], (override, name)
            assert compose(base)["services"][name]["cap_add"] == ["SYS_NICE"], (base.name, name)


@pytest.mark.parametrize(("base", "override"), [("docker-compose.yml", "rt-group-sched.yml"),
                                               ("compose.safety-host.yml", "rt-group-sched.safety-host.yml")])
def test_real_time_budgets_fit_the_daemons_and_cover_every_fifo_container(base: str, override: str) -> None:
    budgets = {n: s["cpu_rt_runtime"] for n, s in
               compose(DEPLOY / "overrides" / override)["services"].items()}
    daemon = int(re.search(r"^DOCKERD_RT_US=(\d+)", (REPO / "scripts" / "compose-check.sh").read_text(),
                           re.M).group(1))
    assert 0 < sum(budgets.values()) <= daemon
    services = compose(DEPLOY / base)["services"]
    fifo = {n for n, s in services.items() if "SYS_NICE" in s.get("cap_add", [])}
    if base == "docker-compose.yml":  # and the router, where router-fifo.yml puts it at SCHED_FIFO
        fifo |= {n for n, s in compose(DEPLOY / "overrides" / "router-fifo.yml")["services"].items()
                 if "SYS_NICE" in s.get("cap_add", [])}
    assert set(budgets) == fifo, "every container that may ask for SCHED_FIFO needs a budget"


def test_the_safety_hosts_budget_fits_where_the_cells_own_supervisor_is_scaled_to_zero() -> None:
    # the drill starts compose.safety-host.yml on the cell's engine with the cell's safety_walls at
    # zero: the engine refuses a container whose budget does not fit (cpu.rt_runtime_us: invalid argument)
    cell = compose(DEPLOY / "overrides" / "rt-group-sched.yml")["services"]["safety_walls"]["cpu_rt_runtime"]
    host = compose(DEPLOY / "overrides" / "rt-group-sched.safety-host.yml")["services"]
    assert host["safety_walls"]["cpu_rt_runtime"] <= cell


def test_the_router_at_sched_fifo_runs_the_router_images_command_below_the_cycles_priorities() -> None:
    fifo = compose(DEPLOY / "overrides" / "router-fifo.yml")["services"]["router"]
    image = compose(DEPLOY / "overrides" / "router-image.yml")["services"]["router"]
    cmd = fifo["command"]
    assert cmd[:2] == ["chrt", "--fifo"] and cmd[3:] == image["command"], cmd
    cycle = {n: f.default for n, t in CONFIG_TYPES.items() for f in msgspec.structs.fields(t)
             if f.name == "rt_priority"}  # the deploy configs leave each at its default
    assert set(cycle) == {"sensor_gw", "controller", "safety_walls", "robot_gw"}, cycle
    assert not any("rt_priority" in (DEPLOY / "config" / f"{n}.yaml").read_text() for n in cycle)
    assert 0 < int(cmd[2]) < min(cycle.values()), (cmd[2], cycle)
    assert fifo["user"] == "0:0" and fifo["cap_drop"] == ["ALL"] and fifo["cap_add"] == ["SYS_NICE"]


def test_the_router_override_runs_the_same_config_and_checks_the_port_it_listens_on() -> None:
    router = compose(DEPLOY / "overrides" / "router-image.yml")["services"]["router"]
    shipped = compose(DEPLOY / "docker-compose.yml")["services"]["router"]
    conf = router["command"][router["command"].index("--zenoh") + 1]
    assert conf == shipped["command"][shipped["command"].index("--config") + 1]
    listen = json.loads(re.sub(r"^\s*//.*$", "", (DEPLOY / "zenoh" / "router.json5").read_text(), flags=re.M))
    port = listen["listen"]["endpoints"][0].rsplit(":", 1)[1]
    test = router["healthcheck"]["test"][1:]
    assert test[:4] == ["python", "-m", "hrc.cell.probe", "--tcp"] and test[4].endswith(f":{port}")


def mounted_files() -> set[Path]:
    """Repo paths of every file under /etc/hrc/{zenoh,config} that a compose command names."""
    out = set()
    for _, argv in our_commands():
        for a in argv:
            for prefix, local in MOUNTS.items():
                if a.startswith(prefix + "/"):
                    out.add(local / a[len(prefix) + 1:])
    return out


def test_every_mounted_config_exists_and_passes_validation(tmp_path: Path) -> None:
    files = mounted_files()
    assert {DEPLOY / "config" / f"{s}.yaml" for s in SERVICES} <= files
    assert {DEPLOY / "zenoh" / f"{i}.json5" for i in (*SERVICES, "monitor")} <= files
    for f in files:
        assert f.exists(), f"mounted but missing: {f}"
        if f.suffix == ".yaml":
            if f.stem == "cell":
                load_cell(f)
            else:  # the service's own validation, with the cell spec it names (raises ConfigError)
                load_service(f, CONFIG_TYPES[f.stem], "cell1")
        elif f.suffix == ".json5":
            zenoh.Config.from_file(str(f))  # the binding refuses unknown or mistyped keys
    for path in COMPOSE_FILES:  # host side of every volume: the directories compose mounts
        for name, svc in compose(path)["services"].items():
            for vol in svc.get("volumes", []):
                src = interpolate(vol).split(":", 1)[0]
                generated = src == "./pki" or src.startswith("./pki/")  # never committed
                if src.startswith("./") and not generated:
                    assert (DEPLOY / src).exists(), f"{path.name}:{name}: {src} is not in deploy/"


def test_router_config_is_the_generators_and_loads_in_the_binding_the_router_runs() -> None:
    router = compose(DEPLOY / "docker-compose.yml")["services"]["router"]
    conf = router["command"][router["command"].index("--config") + 1]
    assert conf == f"{zenohcfg.ZENOH_DIR}/router.json5"
    zenoh.Config.from_file(str(DEPLOY / "zenoh" / "router.json5"))
    assert "none" in router["command"][router["command"].index("--rest-http-port") + 1]


def test_router_image_matches_the_python_binding() -> None:
    router = compose(DEPLOY / "docker-compose.yml")["services"]["router"]
    assert router["image"] == f"eclipse/zenoh:{importlib.metadata.version('eclipse-zenoh')}"


def test_shipped_zenoh_configs_are_the_generators_output(tmp_path: Path) -> None:
    zenohcfg.write_all(tmp_path)
    shipped = sorted(p.name for p in (DEPLOY / "zenoh").iterdir())
    assert shipped == sorted(p.name for p in tmp_path.iterdir())
    for name in shipped:
        assert (DEPLOY / "zenoh" / name).read_text() == (tmp_path / name).read_text(), (
            f"deploy/zenoh/{name} is stale: run python -m hrc.zenohcfg")


def test_acl_gives_the_approved_key_to_the_supervisor_alone() -> None:
    acl = zenohcfg.acl_block()
    assert acl["enabled"] and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    subjects = {s["id"]: s for s in acl["subjects"]}
    approved = "hrc/cellx/safety/approved"

    def may_put(identity: str) -> bool:
        for pol in acl["policies"]:
            names = {n for sid in pol["subjects"] for n in subjects[sid].get("usernames", [])}
            names |= {n for sid in pol["subjects"] for n in subjects[sid].get("cert_common_names", [])}
            if identity not in names:
                continue
            for rid in pol["rules"]:
                r = rules[rid]
                if "put" in r["messages"] and "ingress" in r["flows"] and any(
                        zenoh.KeyExpr(k).includes(zenoh.KeyExpr(approved)) for k in r["key_exprs"]):
                    return True
        return False

    allowed = {i for i in zenohcfg.IDENTITIES if may_put(i)}
    # the router only forwards what its own ACL let in (from safety_walls alone)
    assert allowed == {"safety_walls", "router"}


def sent_to_builder(path: str) -> bool:
    """Whether .dockerignore lets PATH into the build context: its rules in order, the last that
    matches the path or a folder above it decides, ``!`` letting in again (Docker's rule)."""
    sent = True
    for line in (REPO / ".dockerignore").read_text().splitlines():
        rule = line.strip()
        if not rule or rule.startswith("#"):
            continue
        keep, pattern = rule.startswith("!"), rule.lstrip("!").rstrip("/")
        parts = path.split("/")
        if any(fnmatch.fnmatchcase("/".join(parts[:n]), pattern) for n in range(1, len(parts) + 1)):
            sent = keep
    return sent


def test_the_build_context_rule_reads_dockerignore_as_docker_does() -> None:
    assert sent_to_builder("core") and sent_to_builder("deploy/zenoh")
    assert not sent_to_builder(".venv") and not sent_to_builder("deploy/pki") and not sent_to_builder("out")


def test_dockerfile_builds_a_slim_non_root_image_of_the_package() -> None:
    text = (DEPLOY / "Dockerfile").read_text()
    args = dict(re.findall(r"^ARG\s+(\w+)=(\S+)", text, re.M))
    froms = [re.sub(r"\$\{(\w+)\}", lambda m: args[m.group(1)], f)
             for f in re.findall(r"^FROM\s+(\S+)", text, re.M)]
    assert froms and all("slim" in f for f in froms), froms  # the default base; BASE_IMAGE names another
    final = text[text.rindex("\nFROM "):]
    assert "build-ca" not in final and "local-wheels" not in final, "the CA bundle, wheels stay in the build"
    users = re.findall(r"^USER\s+(\S+)", text, re.M)
    assert users and users[-1] not in ("root", "0"), users
    assert re.search(r"pip wheel .* \.", text) and "pip install" in text
    for src in re.findall(r"^COPY\s+(?!--from)(\S+)\s", text, re.M):
        assert (REPO / src).exists(), f"Dockerfile copies {src}, which is not in the repo"
        assert sent_to_builder(src.rstrip("/")), f"Dockerfile copies {src}, which .dockerignore keeps out"
    assert not re.search(r"COPY\s+\S*pki", text), "certificates must never be baked into the image"


def test_no_key_or_certificate_is_committed() -> None:
    res = subprocess.run(["git", "ls-files", "deploy"], cwd=REPO, capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"not a git checkout: {res.stderr.strip()}")
    tracked = res.stdout.split()
    assert tracked, "deploy/ is not tracked"
    assert not [f for f in tracked if f.endswith((".key", ".pem", ".crt"))]


def test_dev_certificates_chain_to_the_dev_ca_with_the_identity_as_cn(tmp_path: Path) -> None:
    zenohcfg.make_dev_pki(tmp_path)
    for ident in zenohcfg.IDENTITIES:
        cert = tmp_path / f"{ident}.pem"
        res = subprocess.run(["openssl", "verify", "-CAfile", str(tmp_path / "ca.pem"), str(cert)],
                             capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        subj = subprocess.run(["openssl", "x509", "-in", str(cert), "-noout", "-subject"],
                              capture_output=True, text=True).stdout
        assert re.search(rf"CN\s*=\s*{ident}\b", subj), subj
        assert (tmp_path / f"{ident}.key").stat().st_mode & 0o077 == 0  # keys private
    # every certificate path a shipped config names is one the script writes
    for ident in zenohcfg.IDENTITIES:
        text = (DEPLOY / "zenoh" / f"{ident}.json5").read_text()
        for p in re.findall(rf"{zenohcfg.PKI_DIR}/([\w.-]+)", text):
            assert (tmp_path / p).exists(), f"{ident}.json5 names {p}, which make-dev-certs.sh does not make"


CONTAINER_ID = 10001  # deploy/Dockerfile: the image's user and group


def test_dev_certificates_for_containers_are_readable_by_the_image_user_and_the_ca_key_is_not() -> None:
    """make-dev-certs.sh --group 10001: the containers' user reads the identity keys, not the CA key;
    without the right to change the group the script refuses and says how (never half done)."""
    import tempfile

    base = Path(tempfile.mkdtemp(prefix="hrc-pki-"))
    try:
        base.chmod(0o711)  # the image's user must be able to traverse to the directory
        out = base / "pki"
        res = subprocess.run(["bash", str(zenohcfg.CERT_SCRIPT), "--group", str(CONTAINER_ID), str(out),
                              "router", "monitor"], capture_output=True, text=True)
        if os.geteuid() != 0:
            assert res.returncode == 3 and "sudo" in res.stderr, res.stderr
            assert (out / "router.key").stat().st_mode & 0o077 == 0  # left private
            return
        assert res.returncode == 0, res.stderr
        assert out.stat().st_gid == CONTAINER_ID and out.stat().st_mode & 0o777 == 0o750
        for ident in ("router", "monitor"):
            st = (out / f"{ident}.key").stat()
            assert st.st_gid == CONTAINER_ID and st.st_mode & 0o777 == 0o640
        assert (out / "ca.key").stat().st_mode & 0o077 == 0

        def read_as_image_user(path: Path) -> subprocess.CompletedProcess:
            return subprocess.run(["cat", str(path)], cwd="/",
                                  user=CONTAINER_ID, group=CONTAINER_ID, extra_groups=[],
                                  capture_output=True, text=True)

        assert read_as_image_user(out / "router.key").returncode == 0
        assert read_as_image_user(out / "ca.pem").returncode == 0
        denied = read_as_image_user(out / "ca.key")
        assert denied.returncode != 0 and "Permission denied" in denied.stderr
        # a later run without --group makes private keys again (no group bits carried over)
        res = subprocess.run(["bash", str(zenohcfg.CERT_SCRIPT), str(out), "router"],
                             capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        assert (out / "router.key").stat().st_mode & 0o077 == 0
    finally:
        subprocess.run(["rm", "-rf", str(base)], check=False)


def test_monitor_host_gets_only_the_monitors_credentials() -> None:
    """A monitor host holds its own config, the CA certificate and the monitor's client key: never a
    dictionary (every identity's password) nor another identity's key or config."""
    allowed = {"./zenoh/monitor.json5", "./pki/ca.pem", "./pki/monitor.pem", "./pki/monitor.key"}
    for name, svc in compose(DEPLOY / "compose.monitor-host.yml")["services"].items():
        sources = {interpolate(v).split(":", 1)[0] for v in svc.get("volumes", [])}
        secret = {s for s in sources if s.startswith(("./zenoh", "./pki"))}
        assert secret == allowed, f"{name} mounts {sorted(secret - allowed)} beyond the monitor's own"
