"""`hrc param set safety_walls` against a whole cell (`hrc up --scenario drag`): real processes, the
cell's TLS, certificates and ACL, UDP to the stand-ins; the change seen live in `hrc monitor` and the
Foxglove view, listed in the summary and recorded.

During the drag the operator's request is refused (the robot moves); once it is at rest the same
request is accepted; a wall that would leave the robot outside is refused; the monitor identity and
a forged one (the monitor's certificate with the operator's real user name and password) get no
answer at all (the ACL drops the query: exit 3) and change nothing.
"""

from __future__ import annotations

import asyncio
import json
import math
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
import websockets
import zenoh

from common.bus import zenoh_config
from common.cell import load_cell
from common.messages import Keys, RobotState, decode
from common.procs import free_port
from hrc import findcell, zenohcfg
from recording import iter_messages
from tests.procs import run, start, stop

pytestmark = pytest.mark.slow

WAIT_S = 180.0  # ceilings on a loaded 2-core machine, not floors
REST_TRIES_S = 120.0
SUBPROTOCOL = "foxglove.sdk.v1"
CYCLE_S = 0.004  # hrc up's simulated cell


class FoxgloveClient:
    """Subscribes to one channel of a Foxglove WebSocket server and keeps its messages (a thread)."""

    def __init__(self, port: int, topic: str) -> None:
        self.port, self.topic = port, topic
        self.got: list[dict] = []
        self.ready = threading.Event()
        self.stop = threading.Event()
        self.error = ""
        self.thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)
        self.thread.start()

    async def _run(self) -> None:
        deadline = time.monotonic() + WAIT_S
        while True:
            try:
                async with websockets.connect(f"ws://127.0.0.1:{self.port}", subprotocols=[SUBPROTOCOL],
                                              max_size=None) as ws:
                    await self._talk(ws)
                return
            except OSError as exc:  # the server not up yet
                if time.monotonic() > deadline:
                    self.error = repr(exc)
                    return
                await asyncio.sleep(0.5)

    async def _talk(self, ws: websockets.ClientConnection) -> None:
        channels: dict[str, dict] = {}
        while self.topic not in channels:
            frame = json.loads(await ws.recv())
            if frame["op"] == "advertise":
                channels.update({c["topic"]: c for c in frame["channels"]})
        await ws.send(json.dumps({"op": "subscribe",
                                  "subscriptions": [{"id": 7, "channelId": channels[self.topic]["id"]}]}))
        self.ready.set()
        while not self.stop.is_set():
            try:
                frame = await asyncio.wait_for(ws.recv(), 0.5)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:  # the view stopped
                return
            if isinstance(frame, bytes) and frame[0] == 0x01:
                self.got.append(json.loads(frame[13:]))


LINK_TRIES = 4  # a loaded 2-core machine sometimes misses a tool's 3 s TLS connect: try it again


def tool(*args: str) -> subprocess.CompletedProcess:
    """``python -m ARGS``, again if it could not reach the router at all (load, not behaviour: a tool
    that got a link and then no answer is not retried)."""
    for _ in range(LINK_TRIES):
        r = run(*args, timeout=150)
        if "cannot open a session" not in r.stderr and "cannot reach the router" not in r.stderr:
            break
    return r


def forged_config(out: Path, endpoint: str) -> Path:
    """The monitor's certificate with the operator's real user name and password (a leaked password)."""
    conf = zenohcfg.node_config(zenohcfg.MONITOR, str(out / "pki"), str(out / "zenoh"))
    conf["connect"] = {"endpoints": [endpoint]}
    conf["transport"]["auth"]["usrpwd"] = {"user": zenohcfg.OPERATOR,
                                           "password": zenohcfg.dev_password(zenohcfg.OPERATOR)}
    p = out / "forged.json5"
    p.write_text(json.dumps(conf))
    return p


def ask_while_moving(out: Path, info: dict, deadline: float) -> tuple[float, dict]:
    """As the operator, in this process (no start-up delay): the moment a robot state shows the drag
    moving faster than 20 mm/s, ask the supervisor for a change. (its speed, its answer)"""
    operator = str(out / "zenoh" / f"{zenohcfg.OPERATOR}.json5")
    while True:  # run.json is written before the router listens
        conf = zenoh_config(operator, [info["endpoint"]], [], "client")
        try:
            session = zenoh.open(conf)
            break
        except zenoh.ZError:
            assert time.monotonic() < deadline, "the cell's router never answered"
            time.sleep(0.5)
    keys = Keys(info["cell"])
    seen = threading.Event()
    speed = [0.0]

    def on_state(sample: zenoh.Sample) -> None:
        st = decode(sample.payload.to_bytes(), RobotState)
        v = math.hypot(*st.last_step[0:3]) / CYCLE_S
        if v > 0.02 and not seen.is_set():
            speed[0] = v
            seen.set()

    try:
        sub = session.declare_subscriber(keys.robot_state, on_state)
        assert seen.wait(max(1.0, deadline - time.monotonic())), "the drag never moved the robot"
        req = json.dumps({"name": "limits.speed", "value": 0.2, "by": "operator"}).encode()
        replies = [r.ok for r in session.get(keys.safety_param_set, payload=req, timeout=10) if r.ok]
        sub.undeclare()
    finally:
        session.close()
    assert len(replies) == 1, "no answer from the supervisor"
    return speed[0], json.loads(replies[0].payload.to_bytes())


def test_supervisor_limits_change_only_at_rest_by_the_operator_and_show_everywhere(tmp_path: Path) -> None:
    out = tmp_path / "run"
    up = start("hrc", "up", "--scenario", "drag", "--duration", "200", "--out", str(out), "--summary",
               str(out / "summary.json"), "--quiet", "--no-plot")
    port = free_port()
    fox = None
    client = None
    res: dict[str, object] = {}
    try:
        deadline = time.monotonic() + WAIT_S
        while findcell.read_run(out) is None and up.poll() is None and time.monotonic() < deadline:
            time.sleep(0.2)
        info = findcell.read_run(out)
        assert info is not None, "hrc up wrote no run.json"
        fox = start("hrc", "foxglove", "--run", str(out), "--port", str(port))
        client = FoxgloveClient(port, f"hrc/{info['cell']}/foxglove/parameters")
        res["moving"] = ask_while_moving(out, info, deadline)
        assert client.ready.wait(WAIT_S), client.error
        tries = []
        end = time.monotonic() + REST_TRIES_S
        while time.monotonic() < end:  # what an operator does: ask again once the part is still
            r = tool("hrc.tools.param", "set", "--run", str(out), "safety_walls", "limits.speed", "0.2")
            tries.append((r.returncode, r.stderr.strip()))
            if r.returncode not in (2, 3):  # 3: no answer in 5 s, seen at a load of 20 on 2 cores
                break
            time.sleep(1.0)
        res["tries"] = tries
        lo = tool("hrc.tools.param", "get", "--run", str(out), "safety_walls", "walls.x.lo")
        x_lo = float(lo.stdout.split()[0])
        res["outside"] = tool("hrc.tools.param", "set", "--run", str(out), "safety_walls", "walls.x.hi",
                              repr(x_lo + 0.001))
        res["wall"] = tool("hrc.tools.param", "set", "--run", str(out), "safety_walls", "walls.x.lo",
                           repr(x_lo - 0.01))
        res["monitor"] = tool("hrc.tools.param", "set", "--run", str(out), "--identity", "monitor",
                              "safety_walls", "limits.speed", "0.1")
        res["forged"] = tool("hrc.tools.param", "set", "--run", str(out), "--zenoh",
                             str(forged_config(out, info["endpoint"])), "safety_walls", "limits.speed", "0.1")
        res["persist"] = run("hrc.tools.param", "set", "--run", str(out), "--persist", "safety_walls",
                             "limits.speed", "0.1", timeout=150)  # refused before any link
        res["list"] = tool("hrc", "param", "list", "--run", str(out), "safety_walls")
        res["monitor_view"] = tool("hrc", "monitor", "--run", str(out), "--once", "--json", "--window", "2")
        t_end = time.monotonic() + 10
        while len(client.got) < 2 and time.monotonic() < t_end:
            time.sleep(0.2)
        up.send_signal(signal.SIGTERM)
    finally:
        if client is not None:
            client.stop.set()
        if fox is not None:
            stop(fox)
        _, stderr = up.communicate(timeout=300)
    s = json.loads((out / "summary.json").read_text())
    shown_res = {k: v if isinstance(v, tuple | list) else (v.returncode, v.stdout[-800:], v.stderr[-800:])
                 for k, v in res.items()}
    why = json.dumps(shown_res, indent=1, default=str) + stderr[-2000:]
    assert up.returncode in (0, 128 + signal.SIGTERM), why
    # during the drag: refused, the robot moving
    v, answer = res["moving"]  # type: ignore[misc]
    assert answer["ok"] is False and "moving" in answer["detail"], why
    assert v > 0.02
    # at rest: the same request accepted (before it, only refusals for motion)
    tries = res["tries"]
    assert tries and tries[-1][0] == 0, why  # type: ignore[index]
    assert all("rest" in t[1] or "mov" in t[1] or "no answer" in t[1] for t in tries[:-1]), why  # type: ignore[union-attr]
    outside, wall = res["outside"], res["wall"]
    assert outside.returncode == 2 and "outside the new inner walls" in outside.stderr, why  # type: ignore[union-attr]
    assert wall.returncode == 0, why  # type: ignore[union-attr]
    # neither the monitor identity nor the forged one gets an answer (the ACL), and nothing changed
    for who in ("monitor", "forged"):  # the link was up (a session opened), the query went unanswered
        assert res[who].returncode == 3 and "no answer" in res[who].stderr, why  # type: ignore[union-attr]
    assert res["persist"].returncode == 2 and "cell spec" in res["persist"].stderr, why  # type: ignore[union-attr]
    assert "limits.speed = 0.2\n" in res["list"].stdout, why  # type: ignore[union-attr]
    # listed in the summary and recorded, exactly the two accepted changes
    changes = [(c["service"], c["name"], c["new"], c["by"]) for c in s["parameter_changes"]]
    assert changes == [("safety_walls", "limits.speed", 0.2, "operator"),
                       ("safety_walls", "walls.x.lo", x_lo - 0.01, "operator")], why
    topics = {ch.topic for rec in s["recordings"] for ch, _, _ in iter_messages(rec)}
    assert any(t.endswith("safety/param/change") for t in topics), topics
    assert any(t.endswith("foxglove/parameters") for t in topics), topics
    # shown live: the monitor (started after both) and the Foxglove view (subscribed before them)
    snap = json.loads(res["monitor_view"].stdout)  # type: ignore[union-attr]
    shown = [(c["service"], c["name"], c["old"], c["new"], c["by"]) for c in snap["parameter_changes"]]
    speed0 = load_cell(out / "cell.yaml").limits.speed
    assert [x[1] for x in shown] == ["limits.speed", "walls.x.lo"] and shown[0][2] == speed0, shown
    assert all(c["at"].endswith("Z") for c in snap["parameter_changes"])
    lines = [m["message"] for m in client.got]
    assert len(lines) == 2, lines
    assert f"safety_walls limits.speed: {speed0:.10g} -> 0.2 by operator" in lines[0], lines
    log = (out / "logs" / "safety_walls.log").read_text()
    assert log.count('"param_changed"') == 2 and log.count('"param_refused"') >= 2
