"""The live Foxglove view over real Zenoh sessions, checked with a WebSocket client that speaks the
Foxglove protocol itself (subprotocol foxglove.sdk.v1: serverInfo, advertise, subscribe, binary
message frames): the frame transforms of the published robot poses arrive and decode, the raw
channels are the recording's, and nothing a client sends reaches the cell.
"""

from __future__ import annotations

import asyncio
import json
import math
import struct
import threading
import time
from collections.abc import Iterator

import jsonschema
import pytest
import websockets
import zenoh

from common.messages import Keys, RobotState, Wrench, encode
from hrc.tools.foxglove_live import LiveView
from recording import load_scene
from tests.conftest import REPO

SUBPROTOCOL = "foxglove.sdk.v1"  # what foxglove-sdk 0.30 requires (the app speaks it)
MESSAGE_DATA = 0x01  # server binary opcode
TIMEOUT_S = 30.0  # generous: a loaded 2-core machine


class Publisher:
    """A stand-in cell: robot states and wrenches at 250 Hz on the hub until stopped."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.session, self.keys = session, keys
        self.poses: dict[int, tuple] = {}
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)

    def run(self) -> None:
        seq = 0
        while not self.stop.wait(0.004):
            seq += 1
            ns = time.time_ns()
            pose = (1.2 + 1e-4 * seq, 0.1, 1.2, 0.3, -0.2, math.pi)
            self.poses[ns] = pose
            self.session.put(self.keys.robot_state, encode(RobotState(seq=seq, stamp_ns=ns, ipoc=4 * seq,
                                                                       pose=pose)))
            self.session.put(self.keys.wrench, encode(Wrench(seq=seq, stamp_ns=ns, force=(0.0, 0.0, 400.0),
                                                             torque=(0.0, 0.0, 0.0), valid=True)))


@pytest.fixture
def live(zenoh_hub: zenoh.Session, zenoh_client: zenoh.Session, cell: str) -> Iterator[tuple]:
    scene, warning = load_scene(REPO / "deploy" / "config" / "cell.yaml")
    assert not warning
    view = LiveView(zenoh_client, cell, 0, scene)
    pub = Publisher(zenoh_hub, Keys(cell))
    pub.thread.start()
    try:
        yield view, pub
    finally:
        pub.stop.set()
        pub.thread.join(2)
        view.close()


async def talk(port: int, keys: Keys, wanted: set[str], n: int) -> tuple[dict, dict, dict[str, list]]:
    """Connect, wait until every wanted topic is advertised, subscribe, collect n frames of each;
    also try to publish into the cell as a client (advertise + a binary message)."""
    got: dict[str, list] = {t: [] for t in wanted}
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL],
                                  max_size=None) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        info: dict = {}
        channels: dict[str, dict] = {}
        by_sub: dict[int, str] = {}
        while not wanted <= set(channels):
            frame = json.loads(await ws.recv())
            if frame["op"] == "serverInfo":
                info = frame
            elif frame["op"] == "advertise":
                channels.update({c["topic"]: c for c in frame["channels"]})
        subs = [{"id": i, "channelId": channels[t]["id"]} for i, t in enumerate(sorted(wanted))]
        by_sub = {s["id"]: t for s, t in zip(subs, sorted(wanted), strict=True)}
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        # a client trying to publish: the server has no clientPublish capability and must ignore it
        await ws.send(json.dumps({"op": "advertise", "channels": [
            {"id": 1, "topic": keys.approved, "encoding": "json", "schemaName": "x"}]}))
        await ws.send(bytes([0x01]) + struct.pack("<I", 1) + b'{"delta": [1, 0, 0, 0, 0, 0]}')
        while any(len(v) < n for v in got.values()):
            frame = await ws.recv()
            if isinstance(frame, bytes) and frame[0] == MESSAGE_DATA:
                sub_id, log_ns = struct.unpack_from("<IQ", frame, 1)
                got[by_sub[sub_id]].append((log_ns, json.loads(frame[13:])))
        return info, channels, got


def test_transforms_arrive_and_decode_and_clients_cannot_publish(live: tuple, zenoh_hub: zenoh.Session,
                                                                 cell: str) -> None:
    view, pub = live
    keys = Keys(cell)
    foreign: list[str] = []
    mine = {keys.robot_state, keys.wrench}
    sub = zenoh_hub.declare_subscriber(keys.all, lambda s: foreign.append(str(s.key_expr))
                                       if str(s.key_expr) not in mine else None)
    tf, walls, state = f"{keys.prefix}/foxglove/tf", f"{keys.prefix}/foxglove/walls", keys.robot_state
    info, channels, got = asyncio.run(asyncio.wait_for(talk(view.port, keys, {tf, walls, state}, 5),
                                                       TIMEOUT_S))
    time.sleep(0.3)
    sub.undeclare()

    assert not {"clientPublish", "services", "parameters"} & set(info.get("capabilities", []))
    assert foreign == [], f"the live view put {foreign} into the cell"
    assert channels[tf]["schemaName"] == "foxglove.FrameTransforms"
    assert channels[walls]["schemaName"] == "foxglove.SceneUpdate"
    assert channels[state]["schemaName"] == "hrc.RobotState"
    for topic in (tf, walls, state):
        assert channels[topic]["encoding"] == "json" and channels[topic]["schemaEncoding"] == "jsonschema"
        schema = json.loads(channels[topic]["schema"])
        for _, msg in got[topic]:
            jsonschema.validate(msg, schema, cls=jsonschema.Draft202012Validator)
    for _, msg in got[tf]:
        chain = [(t["parent_frame_id"], t["child_frame_id"]) for t in msg["transforms"]]
        assert chain == [("world", "base"), ("base", "flange"), ("flange", "tool")]
        flange = msg["transforms"][1]
        ns = flange["timestamp"]["sec"] * 10**9 + flange["timestamp"]["nsec"]
        assert [flange["translation"][k] for k in "xyz"] == pytest.approx(pub.poses[ns][0:3])
    _, state_msg = got[state][0]
    assert tuple(state_msg["pose"]) == pub.poses[state_msg["stamp_ns"]]  # the raw message, as sent
    ids = {e["id"] for _, m in got[walls] for e in m["entities"]}
    assert ids == {"walls/inner", "walls/outer"}
    assert view.errors == 0
