"""`hrc up`'s plan read without running anything: which processes, in which order, with what."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import pytest

from common.messages import SERVICES
from hrc.cell import plan
from hrc.cli import build_parser

PORTS = plan.Ports(router=7000, rsi=7001, rdt=7002, http=7003)


def args_of(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(["up", *argv])


def make(tmp_path: Path, *argv: str) -> plan.Plan:
    zconf = {i: tmp_path / f"{i}.json5" for i in ("router", *SERVICES, "monitor")}
    configs = {s: tmp_path / f"{s}.yaml" for s in SERVICES}
    return plan.make_plan(args_of(*argv), tmp_path, zconf, PORTS, configs)


def test_the_simulated_cell_starts_router_and_stand_ins_first_then_the_five_services(tmp_path: Path) -> None:
    p = make(tmp_path)
    names = [s.name for s in p.procs]
    assert names == ["router", "sim", *SERVICES]
    assert p.sim and p.endpoint == "tls/127.0.0.1:7000"
    sim = next(s for s in p.procs if s.name == "sim")
    assert not sim.restart and all(s.restart for s in p.procs if s.name != "sim")
    assert "127.0.0.1:7001" in sim.argv and str(p.go_file) in sim.argv
    # every process in the stop order, robot_gw first and the router last
    assert set(plan.STOP_ORDER) == set(names) and plan.STOP_ORDER[0] == "robot_gw"
    assert plan.STOP_ORDER[-1] == "router"
    assert math.isfinite(p.limit_s) and p.limit_s > plan.SCENARIO_TAIL_S


def test_a_real_cell_has_no_stand_ins_and_runs_until_its_duration(tmp_path: Path) -> None:
    p = make(tmp_path, "--rsi-bind", "0.0.0.0:49152", "--sensor", "192.168.1.1",
             "--config-dir", str(tmp_path), "--duration", "60")
    assert not p.sim and [s.name for s in p.procs] == ["router", *SERVICES]
    gw = next(s for s in p.procs if s.name == "robot_gw")
    assert gw.argv[-2:] == ["--rsi-bind", "0.0.0.0:49152"]
    sensor = next(s for s in p.procs if s.name == "sensor_gw")
    assert sensor.argv[-2:] == ["--sensor", "192.168.1.1"]
    assert p.limit_s == 60.0


@pytest.mark.parametrize("argv", [["--rsi-bind", "0.0.0.0:49152"], ["--sensor", "10.0.0.2"],
                                  ["--rsi-bind", "a:1", "--sensor", "b", "--duration", "5"]])
def test_a_real_cell_without_its_own_configs_is_refused(argv: list[str]) -> None:
    why = plan.real_cell_refusal(args_of(*argv))
    assert why is not None and "--config-dir" in why


def test_a_service_on_another_host_runs_in_its_namespace_and_reaches_the_router_there(tmp_path: Path) -> None:
    p = make(tmp_path, "--netns", "safety_walls=hostb@tcp/10.1.0.1:7447", "--router", "tcp/127.0.0.1:9")
    assert p.procs[0].name == "sim"  # an outside router: none of our own
    sw = next(s for s in p.procs if s.name == "safety_walls")
    assert sw.argv[:4] == ["ip", "netns", "exec", "hostb"]
    assert "tls/10.1.0.1:7447" in sw.argv and p.endpoint == "tls/127.0.0.1:9"


def test_drills_are_sorted_by_time(tmp_path: Path) -> None:
    p = make(tmp_path, "--kill", "controller@5", "--kill", "sensor_gw@2", "--at", "3=true")
    assert p.drills.kills == [(2.0, "sensor_gw"), (5.0, "controller")]
    assert p.drills.ats == [(3.0, "true")]


def test_the_simulated_configs_put_the_walls_around_the_start_pose() -> None:
    data = plan.sim_config_data(Path("/r"), "proposed")
    assert set(data) == {*SERVICES, "cell"}
    x = data["cell"]["walls"]["position"][0]
    assert x["lo"] < 1.2 < x["hi"]  # the stand-in starts at x = 1200 mm
    assert data["recorder"]["output_dir"] == "/r/recordings"
