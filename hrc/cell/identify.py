"""``hrc up --scenario identify``: hrc up's side of the payload identification.

The procedure itself is core.identify, run by the controller in place of its admittance model (its
steps go to the supervisor like any command, so the limits and walls apply). Here: the arguments
(``--sim-payload``, ``--write-payload``, ``--identify-settings``), the watch on the controller's
report (keys.identify, a tagged message), the summary's ``payload_identified`` block and its
table rows, the figures of the motion from the robot stand-in's trace, and writing the payload
block of a cell spec.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import threading
from pathlib import Path

import msgspec
import numpy as np
import yaml
import zenoh

from common.cell import CellSpec
from common.config import ConfigError, from_mapping, read_mapping
from common.messages import Keys, decoder
from core.frames import abc9, log9, mul9_t
from core.identify import IdentifyReport, IdentifySettings
from core.units import MM_PER_M
from hrc.argcheck import parsed_by
from sim import cell as simcell

SCENARIO = "identify"
RAD_PER_DEG = math.pi / 180.0
T_UNIX, D_XYZ, XYZ, ABC = 0, slice(2, 5), slice(8, 11), slice(11, 14)  # sim.cell.TRACE_COLUMNS


def add_arguments(p: argparse.ArgumentParser) -> None:
    """hrc up's options for the identify scenario."""
    p.add_argument("--sim-payload", type=parsed_by(simcell.parse_payload), metavar="MASS,CX,CY,CZ",
                   help="identify scenario: the load the stand-in carries (kg; m, sensor frame), other "
                        "than the spec's, so the procedure has something to find")
    p.add_argument("--write-payload", metavar="FILE",
                   help="identify scenario: write the identified payload into this cell spec's payload "
                        "block (created if missing; the rest of the file is kept); only when identified")
    p.add_argument("--identify-settings", type=_settings, metavar="JSON",
                   help="identify scenario: core.identify.IdentifySettings as JSON, e.g. '{\"tilt\": 0.2}'")


def _settings(text: str) -> str:
    try:
        msgspec.json.decode(text, type=IdentifySettings)
    except msgspec.DecodeError as exc:
        raise argparse.ArgumentTypeError(f"{exc}") from None
    return text


def refusal(args: argparse.Namespace) -> str | None:
    """Why these identify options cannot be used, or None."""
    ident = getattr(args, "scenario", "") == SCENARIO
    for opt in ("sim_payload", "write_payload", "identify_settings"):
        if getattr(args, opt, None) and not ident:
            return f"--{opt.replace('_', '-')} belongs to --scenario {SCENARIO}"
    if getattr(args, "sim_payload", None) and (args.rsi_bind or args.sensor):
        return "--sim-payload loads the stand-in robot; a real cell carries its own part"
    return None


def controller_args(args: argparse.Namespace) -> list[str]:
    """The controller's extra arguments for this run."""
    if getattr(args, "scenario", "") != SCENARIO:
        return []
    return ["--identify", getattr(args, "identify_settings", None) or "{}"]


def sim_args(args: argparse.Namespace) -> list[str]:
    """The stand-ins' extra arguments for this run."""
    payload = getattr(args, "sim_payload", None)
    return ["--payload", payload] if getattr(args, "scenario", "") == SCENARIO and payload else []


class IdentifyWatch:
    """hrc up's subscription to the controller's report (its first one)."""

    def __init__(self, session: zenoh.Session, keys: Keys) -> None:
        self.lock = threading.Lock()
        self.report: IdentifyReport | None = None
        self.dec = decoder(IdentifyReport)
        self.sub: zenoh.Subscriber | None = session.declare_subscriber(keys.identify, self._on_report)

    def _on_report(self, sample: zenoh.Sample) -> None:
        try:
            report = self.dec.decode(sample.payload.to_bytes())
        except msgspec.DecodeError:
            return
        with self.lock:
            if self.report is None:
                self.report = report

    def close(self) -> None:
        """Undeclare (before the session closes); the report stays readable. Twice is once."""
        if self.sub is not None:
            self.sub.undeclare()
            self.sub = None


def _rot_steps(abc_deg: np.ndarray) -> np.ndarray:
    """Per cycle: the base-frame rotation increment between consecutive commanded orientations, rad."""
    mats = [abc9(*(float(v) * RAD_PER_DEG for v in row)) for row in abc_deg]
    return np.array([log9(mul9_t(b, a)) for a, b in itertools.pairwise(mats)]).reshape(-1, 3)


RKORR_DECIMALS = 4  # robot_gw writes RKorr with 4 decimals (mm, deg): the corrections' resolution


def resolution_tolerance(ts: float) -> tuple[float, float]:
    """How far (m/s^2, rad/s^2) a change of two RKorr corrections may exceed a ramp from rounding alone:
    each of three components off by half a unit of the last decimal, twice."""
    unit = 10.0 ** -RKORR_DECIMALS * math.sqrt(3.0)
    return unit / MM_PER_M / (ts * ts), unit * RAD_PER_DEG / (ts * ts)


def motion_during(trace: np.ndarray | None, spec: CellSpec,
                  late_ipocs: list[int] | tuple[int, ...] = ()) -> dict:
    """What the robot was told to do during the procedure (robot-trace.csv: RKorr per cycle and the
    commanded pose RSol). The change of the correction from one cycle to the next over ts^2, in the
    KUKA stand-in's own measure (translation m/s^2, A B C rad/s^2), over the changes the gateway
    decided: not into or out of a cycle whose reply came late (``late_ipocs``: the robot applied
    zero itself, and the gateway's next reply was sent before it could know); how far the commanded
    pose went relative to the walls (the share of the way to the outer wall; above 1: past it)."""
    if trace is None or len(trace) < 3:
        return {}
    ts = spec.cycle.cycle_s
    # one row per IPOC: a cycle the stand-in skipped (its host stalled it) had no correction at all,
    # like a late one
    ipoc = trace[:, 1].astype(np.int64)
    slot = (ipoc - ipoc[0]) // spec.cycle.ipoc_per_cycle
    d = np.zeros((int(slot[-1]) + 1, 6))
    d[slot] = trace[:, D_XYZ.start:D_XYZ.start + 6]
    late = np.ones(len(d), dtype=bool)
    late[slot] = np.isin(ipoc, np.asarray(late_ipocs, dtype=np.int64))
    change = np.diff(d, axis=0)  # row i: correction i+1 minus correction i
    a_t = np.linalg.norm(change[:, :3], axis=1) / MM_PER_M / (ts * ts)
    a_r = np.linalg.norm(change[:, 3:], axis=1) * RAD_PER_DEG / (ts * ts)
    keep = ~(late[1:] | late[:-1])  # into a late (or skipped) cycle, or out of it
    tol_t, tol_r = resolution_tolerance(ts)
    over = (a_t > spec.limits.a_max + tol_t) | (a_r > spec.limits.rot_a_max + tol_r)
    rot = _rot_steps(trace[:, ABC])
    out: dict = {
        "max_commanded_accel_mps2": round(float(a_t[keep].max(initial=0.0)), 4),
        "a_max_mps2": spec.limits.a_max,
        "max_commanded_rot_accel_radps2": round(float(a_r[keep].max(initial=0.0)), 4),
        "rot_a_max_radps2": spec.limits.rot_a_max,
        "resolution_tolerance": [round(tol_t, 4), round(tol_r, 4)],
        "cycles_over_a_max": int(np.count_nonzero(over & keep)),
        "late_cycles": int(np.count_nonzero(late)),  # late or skipped by the stand-in
        "changes_at_late_cycles_over_a_max": int(np.count_nonzero(over & ~keep)),
        "max_rot_speed_radps": round(float(np.linalg.norm(rot, axis=1).max() / ts), 4),
    }
    w = spec.walls
    if w is not None:
        centre = abc9(*w.centre_abc)
        coords = np.array([log9(mul9_t(abc9(*(float(v) * RAD_PER_DEG for v in row)), centre))
                           for row in trace[:, ABC]])
        pos = trace[:, XYZ] / MM_PER_M
        depth = []
        for col, ax in zip((*pos.T, *coords.T), (*w.position, *w.orientation), strict=True):
            c, half = 0.5 * (ax.lo + ax.hi), 0.5 * (ax.hi - ax.lo)
            depth.append(float(np.max(np.abs(col - c))) / (half + ax.margin))
        out["max_orientation_rad"] = round(float(np.max(np.abs(coords))), 4)
        out["wall_reach"] = round(max(depth), 4)  # 1.0: at the outer wall
        out["past_outer_wall"] = max(depth) > 1.0
    return out


ROBOT_FIGURES = ("late", "accel_over_limit", "max_commanded_accel_mps2", "max_commanded_rot_accel_radps2")


def summary_block(report: IdentifyReport | None, trace: np.ndarray | None, spec: CellSpec,
                  robot: dict | None = None) -> dict:
    """The summary's keys for an identify run: ``payload_identified`` (None if not identified),
    ``identification`` (how it went) and problems."""
    if report is None:
        return {"payload_identified": None, "identification": {"ok": False, "reason": "no report from the "
                "controller (it did not finish: see its log)"}}
    info = {"ok": report.ok, "reason": report.reason, "poses": report.poses, "tilt_rad": report.tilt_rad,
            "planned_condition": report.planned_condition, "torque_rms_nm": report.torque_rms_nm,
            "duration_s": round(report.cycles * spec.cycle.cycle_s, 2),
            "samples": [msgspec.to_builtins(s) for s in report.samples],
            "motion": motion_during(trace, spec, (robot or {}).get("late_ipocs", ())),
            # the robot stand-in's own counts over every cycle (late ones too: sim/kuka.py)
            "robot": {k: (robot or {})[k] for k in ROBOT_FIGURES if k in (robot or {})}}
    block = None
    if report.ok:
        block = {"mass_kg": report.mass_kg, "com_m": list(report.com_m or ()),
                 "force_offset_n": list(report.force_offset_n or ()),
                 "torque_offset_nm": list(report.torque_offset_nm or ()),
                 "condition": report.condition, "force_rms_n": report.force_rms_n}
    return {"payload_identified": block, "identification": info}


def rows(s: dict) -> list[tuple[str, str]]:
    """The summary table's rows for an identify run (none for another)."""
    if "identification" not in s:
        return []
    info = s["identification"]
    p = s.get("payload_identified")
    out: list[tuple[str, str]] = []
    if p:
        com = ", ".join(f"{1000 * v:+.1f}" for v in p["com_m"])
        out.append(("payload identified",
                    f"{p['mass_kg']:.3f} kg, centre of mass ({com}) mm, condition {p['condition']:.2f}, "
                    f"force residual {p['force_rms_n']:.3f} N rms, {info['poses']} poses in "
                    f"{info['duration_s']:.1f} s"))
    else:
        out.append(("payload identification", f"[red]refused[/red]: {info['reason']}"))
    m = info.get("motion") or {}
    if m:
        out.append(("identification motion",
                    f"commanded accel max {m['max_commanded_rot_accel_radps2']} rad/s^2 (limit "
                    f"{m['rot_a_max_radps2']}), {m['max_commanded_accel_mps2']} m/s^2 "
                    f"(limit {m['a_max_mps2']}), "
                    f"{m['cycles_over_a_max']} over ({m['late_cycles']} late cycles aside); walls reached "
                    f"{100 * m.get('wall_reach', 0):.0f} % of the way to the outer wall"))
    return out


def write_payload(path: Path, report: IdentifyReport, gravity: tuple[float, float, float]) -> None:
    """Put the identified payload into the cell spec at ``path`` (its other fields kept); a new file
    holds the payload block alone. Raises ConfigError if the result is not a valid cell spec."""
    data = read_mapping(path) if path.exists() else {}
    data["payload"] = {"mass": report.mass_kg, "com": list(report.com_m or ()),
                       "force_offset": list(report.force_offset_n or ()),
                       "torque_offset": list(report.torque_offset_nm or ()), "gravity": list(gravity)}
    from_mapping(json.loads(json.dumps(data)), CellSpec, str(path))  # a valid spec, or ConfigError
    text = yaml.safe_dump(data, sort_keys=False)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


__all__ = ["ConfigError", "IdentifyWatch", "add_arguments", "rows", "summary_block", "write_payload"]
