"""The compose files start: their depends_on graph is acyclic, names only services that exist (or
are optional), waits only on healthchecks that exist, and a step-by-step model of `docker compose up`
(what each service needs before it can run and before its healthcheck can pass) reaches every
service without a deadlock, in both the real and the `sim` profile. No engine runs here: this checks
the files against what the services are known to need (the facts in NEEDS_TO_RUN / NEEDS_FOR_HEALTH,
each taken from the service's code and cited there).
"""

from __future__ import annotations

import copy
import re
from pathlib import Path

import pytest
import yaml

from tests.conftest import REPO

DEPLOY = REPO / "deploy"
MAIN = DEPLOY / "docker-compose.yml"
COMPOSE_FILES = sorted([MAIN, *DEPLOY.glob("compose.*.yml")])
_VAR = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)(?::?([-?])([^}]*))?\}")

# What a service must find before it can keep running (else it exits):
# sensor_gw exits 3 without the sensor's calibration page (services/sensor_gw/shell.py,
# obtain_calibration); with profile sim that page is the stand-in's, i.e. `sim` healthy.
NEEDS_TO_RUN = {"sim": {"sensor_gw": {"sim"}}, "real": {}}
# What a service's healthcheck needs besides the service itself: every `hrc.tools.health` check asks over
# the router; sensor_gw is ok only while records stream (health.ok = streaming), which in the sim
# profile needs the stand-in running.
NEEDS_FOR_HEALTH = {"sim": {"sensor_gw": {"sim"}}, "real": {}}
ONE_SHOT = {"sim_start"}  # runs to completion (restart "no", a finite command)
GO_WRITER, ROBOT = "sim_start", "sim"  # the stand-in robot starts RSI once the go file appears


def compose(path: Path) -> dict:
    return yaml.safe_load(path.read_text())


def env_file(path: Path) -> dict[str, str]:
    out = {}
    for line in path.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            k, v = line.split("=", 1)
            out[k] = v
    return out


def interpolate(text: str, env: dict[str, str]) -> str:
    """Compose interpolation: the env's value, else the default; a required one gets a placeholder."""
    def sub(m: re.Match) -> str:
        if m.group(1) in env:
            return env[m.group(1)]
        return m.group(3) if m.group(2) == "-" else "192.0.2.1"

    return _VAR.sub(sub, text)


def active(doc: dict, profiles: set[str]) -> dict[str, dict]:
    return {n: s for n, s in doc["services"].items()
            if not s.get("profiles") or set(s["profiles"]) & profiles}


def deps(svc: dict) -> dict[str, dict]:
    d = svc.get("depends_on", {})
    return {n: {"condition": "service_started"} for n in d} if isinstance(d, list) else d


def start_order(doc: dict, profiles: set[str]) -> tuple[list[str], dict[str, str], dict[str, dict[str, str]]]:
    """Play `docker compose up` on the model: (start order, final state per service, the states of
    every service at the moment each one started). Raises AssertionError on a structural error."""
    mode = "sim" if "sim" in profiles else "real"
    svcs = active(doc, profiles)
    state = dict.fromkeys(svcs, "pending")
    seen_at_start: dict[str, dict[str, str]] = {}
    order: list[str] = []
    ready = {"service_started": {"started", "healthy", "completed"}, "service_healthy": {"healthy"},
             "service_completed_successfully": {"completed"}}

    def met(name: str) -> bool:
        for dep, spec in deps(svcs[name]).items():
            if dep not in svcs:
                assert spec.get("required", True) is False, f"{name} needs {dep}, which is not active"
                continue
            if state[dep] not in ready[spec["condition"]]:
                return False
        return True

    changed = True
    while changed:
        changed = False
        for name in svcs:
            if state[name] == "pending" and met(name):
                seen_at_start[name] = dict(state)
                needs = NEEDS_TO_RUN[mode].get(name, set()) & set(svcs)
                state[name] = "exited" if any(state[n] != "healthy" for n in needs) else "started"
                order.append(name)
                changed = True
            elif state[name] == "started":
                if name in ONE_SHOT:
                    state[name] = "completed"
                    changed = True
                elif "healthcheck" in svcs[name]:
                    needs = NEEDS_FOR_HEALTH[mode].get(name, set()) & set(svcs)
                    if all(state[n] in ("started", "healthy") for n in needs):
                        state[name] = "healthy"
                        changed = True
    return order, state, seen_at_start


@pytest.mark.parametrize("path", COMPOSE_FILES, ids=lambda p: p.name)
def test_depends_on_names_services_of_the_file_and_waits_only_on_healthchecks(path: Path) -> None:
    doc = compose(path)
    for name, svc in doc["services"].items():
        for dep, spec in deps(svc).items():
            assert dep in doc["services"], f"{path.name}:{name} depends on unknown service {dep}"
            if spec["condition"] == "service_healthy":
                assert "healthcheck" in doc["services"][dep], f"{path.name}:{name} waits on {dep}'s health"
            target_profiles = set(doc["services"][dep].get("profiles", []))
            own_profiles = set(svc.get("profiles", []))
            if target_profiles and not (own_profiles and own_profiles <= target_profiles):
                assert spec.get("required") is False, (
                    f"{path.name}:{name} needs {dep}, which only exists with profile {target_profiles}")


@pytest.mark.parametrize("path", COMPOSE_FILES, ids=lambda p: p.name)
def test_depends_on_graph_is_acyclic(path: Path) -> None:
    graph = {n: set(deps(s)) for n, s in compose(path)["services"].items()}
    done: set[str] = set()
    while len(done) < len(graph):
        free = {n for n, d in graph.items() if n not in done and d <= done | (set(d) - set(graph))}
        assert free, f"{path.name}: a cycle among {sorted(set(graph) - done)}"
        done |= free


@pytest.mark.parametrize("profiles", [set(), {"sim"}], ids=["real", "sim"])
def test_up_reaches_every_service_without_deadlock(profiles: set[str]) -> None:
    doc = compose(MAIN)
    order, state, _ = start_order(doc, profiles)
    svcs = active(doc, profiles)
    assert set(order) == set(svcs), f"never started: {sorted(set(svcs) - set(order))}; states {state}"
    bad = {n: s for n, s in state.items() if s not in ("healthy", "completed")}
    assert not bad, f"did not become healthy: {bad}"
    assert order[0] == "router"


def test_the_stand_in_robot_moves_only_once_the_cell_is_healthy() -> None:
    doc = compose(MAIN)
    order, _, seen = start_order(doc, {"sim"})
    at_go = seen[GO_WRITER]
    for svc in ("robot_gw", "sensor_gw", "controller", "recorder"):
        assert at_go[svc] == "healthy", f"the go file is written before {svc} is healthy"
    assert order.index(ROBOT) < order.index("sensor_gw")  # the calibration page exists first
    # and the file the robot waits for is the one sim_start writes, in a volume both mount
    sim, go = doc["services"][ROBOT], doc["services"][GO_WRITER]
    waits = sim["command"][sim["command"].index("--go-file") + 1]
    writes = go["command"][go["command"].index("--go") + 1]
    assert waits == writes
    mount_of = {v.split(":")[1]: v.split(":")[0] for v in sim["volumes"]}
    assert str(Path(waits).parent) in mount_of
    assert f"{mount_of[str(Path(waits).parent)]}:{Path(waits).parent}" in go["volumes"]
    assert mount_of[str(Path(waits).parent)] in doc["volumes"]  # a named volume, shared


def test_sim_healthcheck_and_sensor_gw_meet_on_the_same_port() -> None:
    doc = compose(MAIN)
    env = env_file(DEPLOY / "sim.env")
    sim = [interpolate(a, env) for a in doc["services"]["sim"]["command"]]
    probe = [interpolate(a, env) for a in doc["services"]["sim"]["healthcheck"]["test"]]
    sensor = [interpolate(a, env) for a in doc["services"]["sensor_gw"]["command"]]
    http = sim[sim.index("--http-port") + 1]
    assert sensor[sensor.index("--http-port") + 1] == http
    assert probe[probe.index("--http") + 1] == f"http://127.0.0.1:{http}/netftapi2.xml"
    assert sensor[sensor.index("--rdt-port") + 1] == sim[sim.index("--ati-port") + 1]
    assert sensor[sensor.index("--sensor") + 1] == "127.0.0.1"
    robot = [interpolate(a, env) for a in doc["services"]["robot_gw"]["command"]]
    assert robot[robot.index("--rsi-bind") + 1] == sim[sim.index("--gateway") + 1]


def test_the_model_finds_the_deadlock_of_the_old_order() -> None:
    """The shape that deadlocked (the stand-ins waiting for sensor_gw healthy, sensor_gw needing the
    stand-in's page) must fail the model, or the model proves nothing."""
    doc = copy.deepcopy(compose(MAIN))
    doc["services"]["sim"]["depends_on"] = {"robot_gw": {"condition": "service_healthy"},
                                            "sensor_gw": {"condition": "service_healthy"}}
    doc["services"]["sensor_gw"]["depends_on"] = {"router": {"condition": "service_healthy"}}
    order, state, _ = start_order(doc, {"sim"})
    assert state["sensor_gw"] == "exited" or "sim" not in order
