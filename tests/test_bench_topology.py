"""bench.bench_topology models the cell it claims to: its "cell" pattern is the services' own code.

The floor it measures is only worth something if the null services subscribe and publish what the
real ones do; the services' subscriptions and publishers are read from their source with ``ast``,
so a change of the cell's dataflow that the benchmark does not follow fails here.
"""

from __future__ import annotations

import argparse
import ast

import pytest

from bench import bench_topology as topo
from bench.bench_cell import all_process_jiffies, jiffies_between
from common.messages import ApprovedCommand, MotionCommand, RobotState, SafetyStatus, Wrench, decoder
from tests.conftest import REPO

# the Keys attribute of each cycle key the benchmark models
KEY_OF_ATTR = {"robot_state": topo.STATE, "wrench": topo.WRENCH, "command": topo.COMMAND,
               "approved": topo.APPROVED, "safety_status": topo.STATUS}
CYCLE_KEYS = frozenset(KEY_OF_ATTR.values())


def declared(service: str, method: str) -> set[str]:
    """The cycle keys a service's code passes to ``svc.<method>(keys.X, ...)`` (``keys.all``: every one)."""
    found: set[str] = set()
    for path in (REPO / "services" / service).glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if not (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Attribute)):
                continue
            called = node.func.attr if isinstance(node.func, ast.Attribute) else getattr(node.func, "id", "")
            if called not in (method, "LateJoiner"):
                continue
            if called == "LateJoiner" and method == "subscriber" and node.args[1:]:
                attr = node.args[1].attr if isinstance(node.args[1], ast.Attribute) else ""
                found |= set(CYCLE_KEYS) if attr == "all" else set()
                continue
            if called == "LateJoiner":
                continue
            attr = node.args[0].attr
            if attr in KEY_OF_ATTR:
                found.add(KEY_OF_ATTR[attr])
    return found


def published(name: str, role: topo.Role) -> set[str]:
    keys = {k for _, k in role.answers} | ({role.paced} if role.paced else set())
    return keys | ({topo.STATUS} if name == "safety_walls" else set())


@pytest.mark.parametrize("service", topo.ROLES)
def test_the_cell_pattern_subscribes_what_the_service_subscribes(service: str) -> None:
    assert set(topo.TOPOLOGIES["cell"][service].subs) == declared(service, "subscriber")


@pytest.mark.parametrize("service", topo.ROLES)
def test_the_cell_pattern_publishes_what_the_service_publishes(service: str) -> None:
    assert published(service, topo.TOPOLOGIES["cell"][service]) == declared(service, "publisher")


@pytest.mark.parametrize("name", sorted(topo.TOPOLOGIES))
def test_every_topology_is_closed(name: str) -> None:
    """Every key someone subscribes is published by someone, and every answer's trigger is subscribed."""
    t = topo.TOPOLOGIES[name]
    out = set().union(*(published(n, r) for n, r in t.items()))
    for n, role in t.items():
        assert set(role.subs) <= out, (n, set(role.subs) - out)
        assert {trigger for trigger, _ in role.answers} <= set(role.subs), n
    assert {topo.STATE, topo.COMMAND, topo.APPROVED} <= out  # the cycle itself
    assert topo.APPROVED in t["robot_gw"].subs  # the approval comes back to the robot's gateway


def test_events_per_cycle_counts_each_receive_and_publish() -> None:
    e = topo.events_per_cycle(topo.TOPOLOGIES["cell"])
    # robot_gw: state out, approved in, status in at 50 of 250 Hz; the supervisor: three in, two out
    assert e == {"robot_gw": 2.2, "sensor_gw": 2.0, "controller": 3.0, "safety_walls": 4.2, "recorder": 4.2}
    assert sum(topo.events_per_cycle(topo.TOPOLOGIES["one_chain"]).values()) < sum(e.values())


def test_payloads_are_the_real_messages() -> None:
    p = topo.payloads()
    for key, kind in ((topo.STATE, RobotState), (topo.WRENCH, Wrench), (topo.COMMAND, MotionCommand),
                      (topo.APPROVED, ApprovedCommand), (topo.STATUS, SafetyStatus)):
        msg = decoder(kind).decode(p[key])
        assert isinstance(msg, kind)
    assert len(decoder(Wrench).decode(p[topo.WRENCH]).samples()) == 4  # 1 kHz records in a 4 ms cycle
    carrier = topo.TOPOLOGIES["one_chain"]["controller"]
    assert topo.sized(topo.COMMAND, carrier, p) == p[topo.COMMAND] + p[topo.STATE] + p[topo.WRENCH]


def test_a_short_run_moves_every_message_over_real_sessions(tmp_path) -> None:
    """Five processes and a router on loopback: each subscribed key arrives, nothing else does."""
    args = argparse.Namespace(duration=0.5, warmup=2.0)
    res = topo.run_topology("cell", args, tmp_path)
    for name, role in topo.TOPOLOGIES["cell"].items():
        counts = res["counts"][name]
        assert counts is not None, f"{name} did not stop cleanly"
        assert set(counts) == set(role.subs), name
        assert all(n > 0 for n in counts.values()), (name, counts)
    assert set(res["roles"]) == {*topo.ROLES, "router"}


def test_cpu_accounting_counts_new_processes_whole_and_leaves_out_the_skipped() -> None:
    before = {1: 100, 2: 50}
    after = {1: 130, 2: 70, 3: 5}  # 3 started between the snapshots: all of its time counts
    assert jiffies_between(before, after) == 30 + 20 + 5
    assert jiffies_between(before, after, {2}) == 30 + 5


def test_cpu_accounting_sees_this_process_run() -> None:
    """Per process, from the scheduler's runtime: a 0.2 s busy loop shows as at least 0.1 s."""
    import os
    import time

    hz = os.sysconf("SC_CLK_TCK")
    a = all_process_jiffies()[os.getpid()]
    end = time.process_time() + 0.2
    while time.process_time() < end:
        pass
    assert all_process_jiffies()[os.getpid()] - a >= 0.1 * hz
