"""End to end: ``hrc experiment ...`` as real processes; files, columns and the orderings we find."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from hrc.experiments import calibrate, metrics, paper, robustness
from hrc.experiments.io import CLOSED_LOOP_COLUMNS, OPEN_LOOP_COLUMNS
from tests.procs import run


def _ok(*args: str, timeout: float = 120) -> str:
    proc = run("hrc", "experiment", *args, timeout=timeout)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_paper_experiment_files_and_ordering(tmp_path: Path) -> None:
    out = _ok("paper", "--out", str(tmp_path))
    assert "28.8" in out and "stopping time" in out  # the claims table is printed
    res = json.loads((tmp_path / "results.json").read_text())
    assert set(res["models"]) == {"fixed", "reference", "proposed", "guarded"}
    assert res["params"]["proposed"]["model"] == "proposed"
    assert res["params"]["fixed"]["axes"][0]["b_d"] == 120.0
    for name in ("acceleration", "constant", "stopping", "reversal"):
        assert name in res["profile"]["phases"]
    stop = {m: r["stop_time_s"] for m, r in res["models"].items()}
    assert all(v is not None and v > 0 for v in stop.values()), stop
    # the paper's ordering: the proposed model stops faster than both others
    assert stop["proposed"] < stop["reference"]
    assert stop["proposed"] < stop["fixed"]
    claim = {(c["name"], c["comparison"]): c for c in res["claims"]}
    ours = claim[("stopping time", "proposed vs reference")]["ours"]
    assert ours == pytest.approx(stop["proposed"] / stop["reference"] - 1.0)
    # the paper's claims stand beside the paper's model only; the project's guarded model apart
    assert {c["comparison"].split()[0] for c in res["claims"]} == {"proposed"}
    own = {(c["name"], c["comparison"]): c for c in res["project_models"]}
    assert all("paper" not in c for c in res["project_models"])
    # the guarded model keeps the proposed model's promises in the paper's scenario
    assert own[("stopping time", "guarded vs reference")]["ours"] <= paper.PAPER_STOP_TIME_VS_REFERENCE
    # and the proposed model's acceleration gain: eq. 8's mass, falling at once while accelerating
    gain = own[("acceleration-phase speed", "guarded vs fixed")]["ours"]
    assert gain > 0.0
    assert gain >= claim[("acceleration-phase speed", "proposed vs fixed")]["ours"] - 1e-9
    assert res["models"]["guarded"]["m_max"] <= res["params"]["guarded"]["axes"][0]["m_max"]

    with (tmp_path / "trace.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == OPEN_LOOP_COLUMNS
    steps = round(res["profile"]["duration_s"] / 0.004)
    assert len(rows) == 4 * steps
    fixed = [r for r in rows if r["model"] == "fixed"]
    assert {float(r["b"]) for r in fixed} == {120.0}
    # the force after the deadband is the profile's force minus 10 N while the push is held
    held = [r for r in fixed if 2.0 <= float(r["t"]) < 5.0]
    assert all(float(r["f"]) == pytest.approx(float(r["f_raw"]) - 10.0) for r in held)
    png = (tmp_path / "figure.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_paper_experiment_refuses_unknown_model(tmp_path: Path) -> None:
    proc = run("hrc", "experiment", "paper", "--out", str(tmp_path), "--models", "fixed,bogus")
    assert proc.returncode == 2
    assert "models" in proc.stderr


def test_robustness_experiment(tmp_path: Path) -> None:
    _ok("robustness", "--out", str(tmp_path))
    res = json.loads((tmp_path / "results.json").read_text())
    m = res["models"]
    # the paper's unstable coefficients (25 kg, 50 N s/m) do make the fixed model tremble
    assert m["fixed"]["trembles"]
    assert m["fixed"]["tremble_index_mps"] > metrics.TREMBLE_THRESHOLD
    # our honest finding, contrary to the paper's Fig. 11: of the paper's three, the reference
    # model trembles least
    assert [m for m in res["most_trembling_first"] if m != "guarded"][-1] == "reference"
    assert res["runs"] and {r["model"] for r in res["runs"]} == set(m)
    with (tmp_path / "trace.csv").open() as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == CLOSED_LOOP_COLUMNS
    assert (tmp_path / "figure.png").stat().st_size > 10_000


def test_robustness_table1_coefficients_do_not_tremble() -> None:
    res, traces = robustness.run(preset="paper")
    assert not any(r["trembles"] for r in res["models"].values()), res["models"]
    assert all(not t.diverged for t in traces.values())


def test_calibrate_tiny_sweep(tmp_path: Path) -> None:
    out = _ok("calibrate", "--out", str(tmp_path), "--b", "25,300", "--ratio", "0.1,1.0")
    assert "calibrating" in out
    res = json.loads((tmp_path / "results.json").read_text())
    shaky = res["trembles"]  # rows: ratio, columns: b
    assert shaky[0][0]  # low b, low m/b trembles
    assert not shaky[0][1] and not shaky[1][1]  # high b does not
    assert res["line"][1] == 0.0
    assert "b 300 N s/m: stable at every m/b swept" in " ".join(out.split())  # not "above sweep"
    assert (tmp_path / "figure.png").stat().st_size > 10_000


def test_suggest_band_rule() -> None:
    """On a synthetic diagram the band follows the acceleration and deceleration lines."""
    cal = {"b": [25.0, 50.0, 100.0, 200.0], "line": [None, 1.0, 0.5, 0.2]}
    base = calibrate.paper_preset("proposed").axes[0]  # b_d 120, m_d 150: m/b 1.25
    band = calibrate.suggest_band(cal, base, margin=0.2)
    assert band["ok"]
    # acceleration line m/b = 1.25 >= 1.2 x line holds down to b = 50; below, the all-trembling
    # column at 25 makes the line infinite
    assert 50.0 <= band["b_min"] < 51.0
    assert band["b_max"] > base.b_d
    for b in (band["b_min"] * 1.01, band["b_max"] * 0.99):
        r = base.m_d / base.b_d if b < base.b_d else calibrate.decel_ratio(b, base)
        assert r >= 1.2 * calibrate.line_at(b, cal["b"], cal["line"]) - 1e-9
    low = calibrate.msgspec.structs.replace(base, m_d=0.1 * base.b_d)
    assert not calibrate.suggest_band(cal, low)["ok"]


def test_paper_peak_force_option(tmp_path: Path) -> None:
    _ok("paper", "--out", str(tmp_path), "--peak-force", "80", "--pause", "12", "--models", "fixed,guarded",
        "--readings")
    res = json.loads((tmp_path / "results.json").read_text())
    rd = res["reference_readings"]["readings"]
    # with the mass held at m_d the reference stops sooner, so the proposed model saves less
    assert rd["mass_fixed"]["stop_time_s"] < rd["reference"]["stop_time_s"]
    assert rd["mass_fixed"]["proposed_stop_saving"] > rd["reference"]["proposed_stop_saving"]
    steps = {s["name"]: s["force"] for s in res["profile"]["definition"]["steps"]}
    assert steps["constant"] == 80.0 and steps["reversal"] == -80.0  # the reverse push follows
    # the fixed model nears (F - deadband) / b_d (4 s of drag is 3.2 time constants)
    assert res["models"]["fixed"]["constant_end_speed_mps"] == pytest.approx(70.0 / 120.0, rel=0.05)


def test_robustness_stiffness_sweep(tmp_path: Path) -> None:
    """The sweep's files, and the guarded model's promises: a pure simulation, so the figures are
    deterministic (no timing), and every goal of issue 11 is asserted (docs/EXPERIMENTS.md)."""
    # 16 closed-loop runs: about 10 s idle; the timeout is a floor for 2 cores shared by 8 sessions
    _ok("robustness", "--out", str(tmp_path), "--stiffness", "100,300,1000,2000", timeout=900)
    res = json.loads((tmp_path / "results.json").read_text())
    assert "2-20 Hz" in res["settings"]["tremble_p2p_definition"]
    runs = {(r["model"], r["stiffness_n_per_m"]): r for r in res["runs"]}
    assert len(runs) == 4 * 4
    m_max = res["params"]["guarded"]["axes"][0]["m_max"]
    for k in (100.0, 300.0, 1000.0, 2000.0):
        g = runs[("guarded", k)]
        assert set(g) >= {"model", "stiffness_n_per_m", "tremble_p2p_mm_s", "max_mass_kg", "diverged"}
        assert not g["diverged"]
        assert g["max_mass_kg"] <= m_max
        assert g["tremble_p2p_mm_s"] < runs[("proposed", k)]["tremble_p2p_mm_s"]
        assert (tmp_path / f"figure-k{k:g}.png").stat().st_size > 10_000
        assert (tmp_path / f"trace-k{k:g}.csv").exists()
        assert g["tremble_p2p_mm_s"] <= 10.0  # the issue-11 goal
    for k in (100.0, 300.0, 1000.0, 2000.0):  # it trembles least of all four at every stiffness
        best = min(runs[(m, k)]["tremble_p2p_mm_s"] for m in ("fixed", "reference", "proposed"))
        assert runs[("guarded", k)]["tremble_p2p_mm_s"] <= best
    # the paper's proposed model is the one whose mass runs away (Gamma, eq. 9)
    assert runs[("proposed", 2000.0)]["max_mass_kg"] > m_max
