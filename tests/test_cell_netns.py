"""The supervisor on another host: safety_walls in its own network namespace, joined by a veth pair,
its traffic over TCP through the router. Cut the link mid-motion, restore it, and watch the robot.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from common.procs import free_port
from core.limits import A_MAX_MPS2
from sim.cell import read_trace
from tests.procs import run

pytestmark = pytest.mark.slow

HOLD_WITHIN_CYCLES = 3
TS = 0.004


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


def _netns_usable() -> str:
    if shutil.which("ip") is None:
        return "the ip command (iproute2) is not installed"
    if os.geteuid() != 0:
        return "network namespaces need root (CAP_NET_ADMIN)"
    probe = f"hrcprobe{uuid.uuid4().hex[:6]}"
    try:
        _ip("netns", "add", probe)
    except subprocess.CalledProcessError as exc:
        return f"ip netns add failed: {exc.stderr.strip()}"
    _ip("netns", "del", probe)
    return ""


@pytest.fixture
def safety_host() -> Iterator[dict]:
    """A second "host": a network namespace with a veth link to this one (10.250.N.0/30)."""
    why = _netns_usable()
    if why:
        pytest.skip(f"no multi-host test here: {why}")
    tag = uuid.uuid4().hex[:6]
    ns, vh, vn = f"hrcsafe{tag}", f"vh{tag}", f"vn{tag}"
    net = 10 + int(tag[:2], 16) % 200
    host_ip, ns_ip = f"10.250.{net}.1", f"10.250.{net}.2"
    _ip("netns", "add", ns)
    try:
        _ip("link", "add", vh, "type", "veth", "peer", "name", vn)
        _ip("link", "set", vn, "netns", ns)
        _ip("addr", "add", f"{host_ip}/30", "dev", vh)
        _ip("link", "set", vh, "up")
        _ip("netns", "exec", ns, "ip", "addr", "add", f"{ns_ip}/30", "dev", vn)
        _ip("netns", "exec", ns, "ip", "link", "set", vn, "up")
        _ip("netns", "exec", ns, "ip", "link", "set", "lo", "up")
        yield {"netns": ns, "link": vh, "router": f"tcp/{host_ip}:{free_port()}"}
    finally:
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        subprocess.run(["ip", "link", "del", vh], capture_output=True)


def test_link_cut_brakes_the_robot_and_it_recovers_only_with_a_healthy_supervisor(
        tmp_path: Path, safety_host: dict) -> None:
    out = tmp_path / "run"
    h = safety_host
    res = run(
        "hrc", "up", "--scenario", "drag", "--out", str(out), "--summary", str(out / "summary.json"),
        "--quiet", "--no-plot", "--router-listen", h["router"],
        "--netns", f"safety_walls={h['netns']}@{h['router']}",
        "--at", f"2.5=ip link set {h['link']} down", "--at", f"4=ip link set {h['link']} up",
        timeout=180,
    )
    s = json.loads((out / "summary.json").read_text())
    why = res.stdout + res.stderr + json.dumps({k: v for k, v in s.items() if k != "events"}, indent=1)
    assert s["rsi_timeouts"] == 0, why
    # the link is down once `ip` has returned (starting it takes a few ms on a loaded machine)
    cut, restore = (d["done_unix"] for d in s["drills"])
    assert all(d["rc"] == 0 for d in s["drills"]), why
    # the supervisor really was cut off: one heartbeat gap that spans the cut
    (gap,) = [g for g in s["heartbeat_gaps"] if g["from_unix"] < restore and g["to_unix"] > cut]
    healthy_again = gap["to_unix"]
    tr = read_trace(out / "robot-trace.csv")
    t = tr[:, 0]
    moving = np.linalg.norm(tr[:, 2:5], axis=1) > 1e-9

    def cycles(a: float, b: float) -> int:
        return int(moving[(t >= a) & (t < b)].sum())

    assert cycles(cut - 0.2, cut) >= 5, why  # it was moving when the link went down (of 50 cycles)
    # braked on the ramp from the cut on: at rest within v / a_max + 3 cycles (+1: the cut lands
    # anywhere in a cycle), every step shorter than the one before
    i_cut = int(np.searchsorted(t, cut))
    steps = np.linalg.norm(tr[i_cut:, 2:5], axis=1)
    budget = int(np.ceil(steps[0] / (A_MAX_MPS2 * TS * TS * 1000.0))) + HOLD_WITHIN_CYCLES + 1
    assert cycles(cut, restore) <= budget, why
    n_brake = cycles(cut, restore)
    assert np.all(np.diff(steps[:n_brake + 1]) <= 1e-4), why  # only ever slower (4-decimal rounding)
    assert cycles(restore, healthy_again) == 0, why  # nothing before the supervisor is back
    assert cycles(healthy_again, healthy_again + 2.0) > 25, why  # and then the cell recovers (of 500)
