"""`hrc up`'s summary judged directly: which facts make which problems, and what is "not measured"."""

from __future__ import annotations

import pytest

from common.messages import SERVICES, Health
from hrc.cell import summary
from hrc.cell.summary import RunFacts, build_summary

CYCLES = 10_000


def health(service: str, **counters: int) -> Health:
    return Health(service=service, seq=1, stamp_ns=1, uptime_s=10.0, counters=counters)


def clean_health(**override: dict[str, int]) -> dict[str, Health]:
    """Every service's answer after a clean simulated run of CYCLES cycles."""
    counters: dict[str, dict[str, int]] = {
        "robot_gw": {"packets": CYCLES, "replies": CYCLES, "holds": 0, "applied_same_ipoc": CYCLES,
                     "no_new_command": 0, "rejected_stale": 0, "malformed": 0},
        "safety_walls": {"approved": CYCLES, "vetoed": 0, "scaled": 0},
        "sensor_gw": {"records": 4 * CYCLES, "published": 4 * CYCLES, "lost": 0, "silences": 0,
                      "restarts": 0, "malformed": 0},
        "controller": {"commands": CYCLES, "no_force_cycles": 0, "nonfinite_forces": 0},
        "recorder": {"messages": 50_000},
    }
    for name, extra in override.items():
        counters[name] = {**counters[name], **extra}
    return {s: health(s, **counters[s]) for s in SERVICES}


def clean_facts(**kw: object) -> RunFacts:
    base = dict(sim=True, sim_report={"kuka": {"cycles": CYCLES, "late": 0, "timed_out": False}},
                health=clean_health(), ran_s=40.0, recordings=["/r/a.mcap"])
    base.update(kw)
    return RunFacts(**base)  # type: ignore[arg-type]


def test_a_clean_run_has_no_problem() -> None:
    s = build_summary(clean_facts())
    assert s["problems"] == [] and s["problems_by_kind"] == {}
    assert s["cycles"] == CYCLES and s["on_time_ratio"] == 1.0 and s["rsi_timeouts"] == 0


HOLDS_AT = int(summary.HOLD_SHARE_MAX * CYCLES)  # the most holds that are not a problem
ON_TIME_AT = round(summary.ON_TIME_MIN * CYCLES)  # the fewest on-time cycles that are not a problem

# (name, facts, expected kinds, a word the problem must contain); the threshold cases come in pairs
CASES = [
    ("on-time at the threshold", dict(health=clean_health(robot_gw={"applied_same_ipoc": ON_TIME_AT})),
     [], ""),
    ("on-time below the threshold", dict(health=clean_health(robot_gw={"applied_same_ipoc": ON_TIME_AT - 1})),
     ["timing"], "on-time ratio 99.89 %"),
    ("80.9 % on time, 1026 held (the issue's run)",
     dict(health=clean_health(robot_gw={"applied_same_ipoc": 8090, "holds": 1026, "no_new_command": 1026})),
     ["timing", "timing"], "1026 of 10000 cycles"),
    ("holds at the threshold",
     dict(health=clean_health(robot_gw={"holds": HOLDS_AT, "no_new_command": HOLDS_AT})), [], ""),
    ("a rejected command hold is not timing",
     dict(health=clean_health(robot_gw={"holds": HOLDS_AT + 1, "rejected_over_limit": HOLDS_AT + 1})),
     ["hold"], "rejected_over_limit"),
    ("supervisor vetoes at a wall",
     dict(health=clean_health(safety_walls={"vetoed": 50, "veto: past the outer wall": 50})),
     ["hold"], "past the outer wall: 50"),
    ("supervisor vetoes for a stale wrench are timing",
     dict(health=clean_health(safety_walls={"vetoed": 50, "veto: wrench stale": 50})),
     ["timing"], "wrench stale: 50"),
    ("three heartbeat gaps (the issue's run)",
     dict(heartbeat_gaps=[{"from_unix": 0.0, "to_unix": 0.138, "stamp_gap_s": 0.138},
                          {"from_unix": 5.0, "to_unix": 5.251, "stamp_gap_s": 0.251},
                          {"from_unix": 9.0, "to_unix": 9.2, "stamp_gap_s": 0.2}]),
     ["timing"], "longest 251 ms"),
    ("heartbeat late at hrc up only: hrc up's own scheduling, not the cell's",
     dict(heartbeat_gaps=[{"from_unix": 0.0, "to_unix": 0.4, "stamp_gap_s": 0.02, "beats_missed": 0}]),
     [], ""),
    ("published beats that never reached hrc up: what the observer missed, no problem of the cell",
     dict(heartbeat_gaps=[{"from_unix": 0.0, "to_unix": 1.1, "stamp_gap_s": 0.0, "beats_missed": 54}]),
     [], ""),
    ("a restarted supervisor's first beat is no gap of its own",
     dict(heartbeat_gaps=[{"from_unix": 0.0, "to_unix": 2.0, "stamp_gap_s": 0.0, "beats_missed": 0,
                           "supervisor_restarted": True}]), [], ""),
    ("two sensor silences (the issue's run)", dict(health=clean_health(sensor_gw={"silences": 2})),
     ["sensor"], "silent 2 time(s)"),
    ("sensor silences before RSI_ON are not the run's",
     dict(health=clean_health(sensor_gw={"silences": 2, "restarts": 1}),
          baseline={"sensor_gw": health("sensor_gw", silences=2, restarts=1)}), [], ""),
    ("lost sensor records", dict(health=clean_health(sensor_gw={"lost": 4000})), ["sensor"], "4000 of"),
    ("a restart", dict(restarts={"controller": 1}, crashes={"controller": [1]}), ["crash", "restart"],
     "exit codes [1]"),
    ("a drill's own crash and restart are the drill, no problem",
     dict(restarts={"controller": 1}, crashes={"controller": [-9]}, killed=["controller"]), [], ""),
    ("a crash besides the drill's is one",
     dict(restarts={"controller": 2}, crashes={"controller": [-9, 1]}, killed=["controller"]),
     ["crash", "restart"], "besides the kill -9 drill's (exit codes [1])"),
    ("a refusal", dict(refusals={"controller": "refusing to start: at `$.payload.mass`"},
                       health={}, ran_s=None, sim_report={}), ["refused"], "$.payload.mass"),
    ("a latch", dict(), ["hold"], "latched a stop 1 time(s)"),
    ("an RSI timeout", dict(sim_report={"kuka": {"cycles": CYCLES, "late": 100, "timed_out": True,
                                                 "error": "RSITimeout"}}),
     ["rsi_timeout", "timing"], "RSITimeout"),
    ("late replies", dict(sim_report={"kuka": {"cycles": CYCLES, "late": 3, "timed_out": False}}),
     ["timing"], "3 late replies"),
    ("cycles the stand-in skipped", dict(sim_report={"kuka": {"cycles": CYCLES, "late": 0, "timed_out": False,
                                                              "sim_skipped_cycles": 2}}),
     ["timing"], "skipped 2 cycle(s)"),
    ("a service that did not answer",
     dict(health={k: v for k, v in clean_health().items() if k != "recorder"}),
     ["health"], "recorder: no health answer"),
    ("a service's own error", dict(health={**clean_health(), "recorder": Health(
        service="recorder", seq=1, stamp_ns=1, uptime_s=1.0, last_error="12 samples dropped")}),
     ["error"], "12 samples dropped"),
    ("malformed input", dict(health=clean_health(robot_gw={"malformed": 7})), ["input"], "malformed: 7"),
    ("a non-finite force reached the model", dict(health=clean_health(controller={"nonfinite_forces": 2})),
     ["error"], "2 non-finite force"),
    ("a low fresh ratio measured elsewhere", dict(extra={"fresh_ratio": 0.95}), ["timing"], "95.00 %"),
    ("the stand-in wrote no report", dict(sim_report={}), ["no_report"], "not measured"),
    ("no cycles", dict(sim_report={"kuka": {"cycles": 0, "late": 0, "timed_out": False}},
                       health=clean_health(robot_gw={"packets": 0, "applied_same_ipoc": 0})),
     ["no_cycles"], "no RSI cycle"),
]


@pytest.mark.parametrize(("name", "facts", "kinds", "word"), CASES, ids=[c[0] for c in CASES])
def test_each_rule_fires_above_its_threshold_and_not_at_it(name: str, facts: dict, kinds: list[str],
                                                            word: str) -> None:
    s = build_summary(clean_facts(**facts), latches=1 if name == "a latch" else 0)
    got = sorted(k for k, texts in s["problems_by_kind"].items() for _ in texts)
    assert got == sorted(kinds), s["problems"]
    assert len(s["problems"]) == len(kinds)
    if word:
        assert any(word in p for p in s["problems"]), s["problems"]


def test_a_real_robot_run_reports_robot_gw_figures_and_not_measured_for_the_robot_side() -> None:
    facts = clean_facts(sim=False, sim_report={})
    s = build_summary(facts)
    assert s["cycles"] == CYCLES and s["cycles_source"] == "robot_gw"
    assert s["rsi_timeouts"] is None and s["late_replies"] is None  # nothing measured them
    assert s["robot_side_reply_latency_ms"] is None and s["final_pose_mm_deg"] is None
    assert s["problems"] == []


def test_a_stopped_run_says_by_what_and_when() -> None:
    s = build_summary(clean_facts(stopped_by="SIGINT", ran_s=2.345))
    assert s["stopped_by"] == "SIGINT" and s["stopped_while"] == "running" and s["ran_s"] == 2.35


def test_counters_of_a_restarted_service_are_not_subtracted_from_the_baseline() -> None:
    facts = clean_facts(health=clean_health(sensor_gw={"silences": 1}), restarts={"sensor_gw": 1},
                        baseline={"sensor_gw": health("sensor_gw", silences=5)})
    assert summary.run_counters(facts, "sensor_gw")["silences"] == 1


CONFIRM = 25  # the cycle check's window (common/cyclecheck.py): held by design at start


def test_the_cycle_checks_start_up_window_is_not_a_timing_problem_but_a_mismatch_is() -> None:
    """The cycles robot_gw and safety_walls hold while confirming a cycle that then matched are left
    out of the ratios and hold shares (and said as such); after a mismatch every held cycle counts."""
    reason = "veto: robot cycle not yet confirmed against the cell spec"
    confirmed = clean_health(
        robot_gw={"applied_same_ipoc": CYCLES - CONFIRM, "holds": CONFIRM, "no_new_command": CONFIRM,
                  "cycle_check": 1, "cycle_held": CONFIRM},
        safety_walls={"approved": CYCLES - CONFIRM, "vetoed": CONFIRM, reason: CONFIRM,
                      "cycle_check": 1, "cycle_held": CONFIRM})
    s = build_summary(clean_facts(health=confirmed))
    assert s["problems"] == [] and s["on_time_ratio"] == 1.0, s["problems"]
    assert s["cycle_check"] == {"robot_gw": 1, "held_while_confirming": CONFIRM}
    mismatch = clean_health(
        robot_gw={"applied_same_ipoc": 0, "holds": CYCLES, "no_new_command": CYCLES,
                  "cycle_check": 2, "cycle_held": CYCLES})
    s = build_summary(clean_facts(health=mismatch))
    assert s["on_time_ratio"] == 0.0 and "timing" in s["problems_by_kind"], s["problems"]


def test_a_heartbeat_gap_is_attributed_to_whoever_missed_the_beats() -> None:
    from common.messages import SafetyStatus
    from hrc.cell.cellwatch import heartbeat_gap

    def beat(seq: int, t: float, epoch: int = 7) -> SafetyStatus:
        return SafetyStatus(seq=seq, stamp_ns=round(t * 1e9), ok=True, latched=False, epoch=epoch)

    assert heartbeat_gap((0.0, beat(1, 0.0)), beat(2, 0.02), 0.02) is None  # 50 Hz: no gap
    own = heartbeat_gap((0.0, beat(1, 0.0)), beat(2, 0.3), 0.3)  # consecutive, 300 ms apart: its own
    assert own is not None and own["stamp_gap_s"] == 0.3 and own["beats_missed"] == 0
    # a router kill: beats published all along (seq 2..55) never reached hrc up
    lost = heartbeat_gap((0.0, beat(1, 0.0)), beat(56, 1.1), 1.1)
    assert lost is not None and lost["stamp_gap_s"] == 0.0 and lost["beats_missed"] == 54
    # hrc up itself descheduled: the beat arrives late but was stamped on time
    late = heartbeat_gap((0.0, beat(1, 0.0)), beat(2, 0.02), 0.4)
    assert late is not None and late["stamp_gap_s"] == 0.02 and late["beats_missed"] == 0  # regular stamps
    restart = heartbeat_gap((0.0, beat(900, 0.0)), beat(1, 2.0, epoch=8), 2.0)
    assert restart is not None and restart["supervisor_restarted"] and restart["stamp_gap_s"] == 0.0


def test_a_real_robot_is_counted_from_rsi_on_and_a_robot_that_stopped_early_is_a_problem() -> None:
    """Before, robot_gw's packets since it started counted: a robot that stopped before RSI_ON
    still looked like a run with cycles, and the run exited 0."""
    real = dict(sim=False, sim_report={})
    before = clean_facts(**real, baseline={"robot_gw": health("robot_gw", packets=CYCLES)},
                         health=clean_health(robot_gw={"last_packet_age_ms": 40_000}))
    s = build_summary(before)
    assert s["cycles"] == 0 and "no_cycles" in s["problems_by_kind"], s["problems"]
    early = clean_facts(**real, baseline={"robot_gw": health("robot_gw", packets=100)},
                        health=clean_health(robot_gw={"last_packet_age_ms": 3_000}))
    s = build_summary(early)
    assert s["cycles"] == CYCLES - 100 and s["robot_silent_at_end_s"] == 3.0
    assert "rsi_stopped" in s["problems_by_kind"], s["problems"]
    on_to_the_end = clean_facts(**real, health=clean_health(robot_gw={"last_packet_age_ms": 4}))
    assert "rsi_stopped" not in build_summary(on_to_the_end)["problems_by_kind"]


def test_what_hrc_up_missed_is_an_observer_note_apart_from_the_cells_problems() -> None:
    gaps = [{"from_unix": 0.0, "to_unix": 1.1, "stamp_gap_s": 0.0, "beats_missed": 54},
            {"from_unix": 3.0, "to_unix": 3.4, "stamp_gap_s": 0.02, "beats_missed": 0}]
    s = build_summary(clean_facts(heartbeat_gaps=gaps))
    assert s["problems"] == []
    notes = s["observer_notes"]
    assert len(notes) == 2 and "54 beats missed" in notes[0] and "hrc up's own scheduling" in notes[1]
    assert build_summary(clean_facts())["observer_notes"] == []


def test_a_hold_count_is_never_shown_beside_a_larger_count_of_holds_by_reason() -> None:
    # the run: 813 holds, and 981 cycles without a new approval (most went on with the last)
    s = build_summary(clean_facts(health=clean_health(robot_gw={"holds": 813, "no_new_command": 981})))
    text = s["problems"][0]
    assert "813 of 10000 cycles" in text and "no_new_command: 981" in text
    assert "(no_new_command: 981" not in text  # not put as the reasons of the 813 holds
    assert "could lead to a hold" in text


def test_a_drill_is_shown_with_its_measured_result_and_not_as_a_problem() -> None:
    s = build_summary(clean_facts(restarts={"controller": 1}, crashes={"controller": [-9]},
                                  killed=["controller"]))
    s["faults"] = [{"service": "controller", "at_s": 3.0, "back_after_s": 3.27, "resumed_after_s": 5.16,
                    "braking": {"speed_at_fault_mps": 0.1, "braking_began_cycles": 1, "at_rest_cycles": 14,
                                "at_rest_budget_cycles": 16}}]
    assert s["problems"] == []
    (what, figure), = summary.drill_rows(s)
    assert what == "drill: kill -9 controller at 3.00 s"
    assert "back after 3.27 s" in figure and "moving again after 5.16 s" in figure
    assert "braking began after 1 cycle(s), at rest after 14" in figure
    s["faults"][0].update(back_after_s=None, resumed_after_s=None)
    assert "not back" in summary.drill_rows(s)[0][1]


def test_the_motion_rows_use_one_definition_of_rest_and_show_rotation_and_the_pullback() -> None:
    tilt = {"peak_speed_mps": 0.0, "peak_rate_deg_s": 14.2, "x_range_m": [0.0, 0.0], "releases": [
        {"phase": "release after tilt", "at_s": 2.8, "watched_s": 4.0, "speed_at_release_mm_s": 0.2,
         "rate_at_release_deg_s": 3.1, "speed_at_end_mm_s": 0.0, "rate_at_end_deg_s": 0.0, "moved_mm": 0.1,
         "moved_deg": 1.2, "rest_after_s": 1.5, "coast_mm": 0.1, "coast_deg": 1.1, "drift_mm": 0.0,
         "drift_deg": 0.01}]}
    rows = dict(summary.motion_rows(tilt, pullback_delay_s=0.61))
    assert "peak rotation rate 14.2 deg/s" in rows["peak TCP speed"]
    assert rows["at rest means"] == summary.AT_REST and "0.1 deg/s" in summary.AT_REST
    assert "3.1 deg/s: at rest after 1.50 s" in rows["release at 2.8 s (release after tilt)"]
    assert rows["pullback delay"].startswith("0.61 s")
    assert not any(k.startswith("stop after release") for k in rows)  # one definition of stopping
