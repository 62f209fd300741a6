"""The service runner (common/runner.py) over real Zenoh sessions, and the one refusal form of all five.

A service is seen (token, health) only once it announces itself, answers health in the one shape,
publishes its log lines, and is gone, every declaration undone in reverse order, when it exits.
"""

from __future__ import annotations

import gc
import math
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh

from common.bus import open_when_ready, query_one, zenoh_config
from common.cell import CellSpec
from common.messages import SERVICES, Health, Keys, RobotState, decode, encode
from common.runner import EXIT_REFUSED, Launch, Policy, Service
from core.payload import PayloadParams
from services.controller.config import ControllerConfig
from services.controller.shell import ControllerShell
from tests.cellspec import write_cell

REPO = Path(__file__).resolve().parents[1]
WAIT_S = 10.0  # generous: a loaded 2-core machine still routes a sample within this


@pytest.fixture(autouse=True)
def _own_signal_handlers() -> Iterator[None]:
    """A Service installs SIGTERM/SIGINT handlers for its process; give pytest its own back."""
    saved = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    yield
    for sig, handler in saved.items():
        signal.signal(sig, handler)
    signal.set_wakeup_fd(-1)  # and its wakeup pipe


def launch(cell: str, endpoint: str, config: object = None) -> Launch:
    return Launch(config=config, keys=Keys(cell), zenoh=zenoh_config(connect=[endpoint]))


def alive(session: zenoh.Session, key: str) -> bool:
    return any(r.ok is not None for r in session.liveliness().get(key, timeout=1.0))


def until(predicate: Callable[[], bool], timeout: float = WAIT_S) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


def health_answer(session: zenoh.Session, key: str) -> Health:
    """The first health answer on ``key``, asked again until one comes (a fresh peer may need a moment)."""
    end = time.monotonic() + WAIT_S
    while True:
        data = query_one(session, key, timeout=1.0)
        if data is not None:
            return decode(data, Health)
        assert time.monotonic() < end, f"no health answer on {key}"


def test_a_service_is_seen_only_once_announced_and_is_gone_after_it_exits(
        cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session) -> None:
    keys = Keys(cell)
    lines: list[str] = []
    log_sub = zenoh_hub.declare_subscriber(keys.log("testsvc"), lambda s: lines.append(s.payload.to_string()))
    order: list[str] = []
    try:
        with Service("testsvc", launch(cell, zenoh_endpoint)) as svc:
            svc.on_exit(lambda: order.append("declared first, undone last"))
            svc.health.zero("widgets")
            svc.on_exit(lambda: order.append("declared second, undone first"))
            assert not alive(zenoh_hub, keys.alive("testsvc"))  # not announced: not seen
            svc.announce()
            assert until(lambda: alive(zenoh_hub, keys.alive("testsvc")))
            svc.health.count("widgets", 3)
            h = health_answer(zenoh_hub, keys.health("testsvc"))
            assert h.service == "testsvc" and h.ok and h.counters == {"widgets": 3}
            svc.log("info", "started", answer=42)
            assert until(lambda: any('"started"' in line for line in lines))
        assert order == ["declared second, undone first", "declared first, undone last"]
        assert until(lambda: not alive(zenoh_hub, keys.alive("testsvc")))
        assert query_one(zenoh_hub, keys.health("testsvc"), timeout=1.0) is None
        assert svc.log.publisher is None  # after the session, the log goes to stderr only
    finally:
        log_sub.undeclare()


def test_the_manual_gc_policy_disables_the_collector_for_the_cycle_and_restores_it(
        cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session) -> None:
    assert gc.isenabled()
    try:
        with Service("testsvc", launch(cell, zenoh_endpoint), Policy(gc="manual")) as svc:
            assert svc.enter_cycle() == "normal scheduling"
            assert not gc.isenabled() and gc.get_freeze_count() > 0
            assert not svc.realtime
        assert gc.isenabled()
    finally:
        gc.enable()
        gc.unfreeze()


def test_the_controller_reports_its_rules_counters_in_health(
        cell: str, zenoh_endpoint: str, zenoh_hub: zenoh.Session) -> None:
    """ControllerCore.no_force_cycles and AdmittanceModel.nonfinite, once kept and never reported."""
    keys = Keys(cell)
    load = PayloadParams(mass=40.0, com=(0.9, 0.0, 0.1))
    config = ControllerConfig(cell=CellSpec(payload=load), realtime=False)
    with Service("controller", launch(cell, zenoh_endpoint, config)) as svc:
        shell = ControllerShell(svc, config)
        svc.announce()
        commands = zenoh_hub.declare_subscriber(keys.command, lambda s: None)
        assert until(lambda: alive(zenoh_hub, keys.alive("controller")))
        for i in range(1, 6):  # robot states and no wrench: every cycle is a no-force cycle
            zenoh_hub.put(keys.robot_state, encode(RobotState(seq=i, stamp_ns=i, ipoc=4 * i,
                                                              pose=(1.0, 0.0, 1.0, 0.0, 0.0, 0.0))))
        assert until(lambda: shell.seq == 5)
        shell.core.model.step((math.nan, 0.0, 0.0, 0.0, math.inf, 0.0))  # past the shell's own filter
        c = health_answer(zenoh_hub, keys.health("controller")).counters
        commands.undeclare()
    assert c["commands"] == 5 and c["no_force_cycles"] == 5 and c["nonfinite_forces"] == 2
    assert c["malformed"] == 0


@pytest.mark.parametrize("service", SERVICES)
def test_every_service_refuses_a_bad_config_in_one_form_with_exit_2(service: str, tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("no_such_field: 1\n")
    write_cell(tmp_path, "cell1")  # the spec it names (cell.yaml beside it) exists: the field is the fault
    res = subprocess.run([sys.executable, "-m", f"services.{service}", "--config", str(bad),
                          "--connect", "tcp/127.0.0.1:9"], cwd=REPO, capture_output=True, text=True,
                         timeout=120)
    prog = "hrc-" + service.replace("_", "-")
    assert res.returncode == EXIT_REFUSED, res.stderr
    assert res.stderr.startswith(f"{prog}: refusing to start: "), res.stderr
    assert "no_such_field" in res.stderr


def test_a_zenoh_file_that_cannot_be_read_is_a_refusal_not_a_traceback(tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, "-m", "services.recorder", "--zenoh",
                          str(tmp_path / "missing.json5"), "--output-dir", str(tmp_path)],
                         cwd=REPO, capture_output=True, text=True, timeout=120)
    assert res.returncode == EXIT_REFUSED, res.stderr
    assert res.stderr.startswith("hrc-recorder: refusing to start: --zenoh "), res.stderr
    assert "Traceback" not in res.stderr


def test_open_when_ready_waits_for_a_late_router_and_gives_up_on_a_stop(zenoh_endpoint: str) -> None:
    """hrc up and the bench open their client sessions while the router may still be starting."""
    stop = threading.Event()
    stop.set()
    assert open_when_ready(zenoh_config(connect=[zenoh_endpoint], mode="client"), 5.0, stop) is None
    hub: list[zenoh.Session] = []
    late = threading.Timer(0.5, lambda: hub.append(zenoh.open(zenoh_config(listen=[zenoh_endpoint]))))
    late.start()
    t0 = time.monotonic()
    session = open_when_ready(zenoh_config(connect=[zenoh_endpoint], mode="client"), 20.0)
    try:
        assert session is not None and hub, "no session although the router came up"
        assert time.monotonic() - t0 >= 0.4  # it waited for the router, not a session of its own
    finally:
        late.join()
        for s in [session, *hub]:
            if s is not None:
                s.close()
    with pytest.raises(zenoh.ZError):  # nobody listens: the last error once the time is up
        open_when_ready(zenoh_config(connect=[zenoh_endpoint], mode="client"), 0.3)
