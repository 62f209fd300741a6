"""Where the part came to rest after each release, and whether it then stayed there (issue 8).

A load whose weight the controller does not compensate exactly (a wrong rotation convention, sensor
mount or centre of mass) leaves a residual wrench; above the deadband it moves the part on its own
after the operator lets go. A correct cell lets the part coast to rest and then holds it. From the
cell stand-in's trace (rows of :data:`TRACE_COLUMNS`, one per RSI cycle) this module finds, for
every release (the operator's push dropping to zero at the start of a phase):

- rest: the first instant after the release from which the TCP speed stays below
  :data:`REST_SPEED_MPS` and the rotation rate below :data:`REST_RATE_RAD_PER_S` for
  :data:`REST_HOLD_S`;
- coast: how far (mm, deg) the part went from the release to rest, the admittance law's doing;
- drift: the farthest (mm, deg) it went from the rest pose until the phase ended;
- moved: the farthest (mm, deg) it went from the release pose until the phase ended;
- the speed and rotation rate at the release (the largest in the :data:`RELEASE_WINDOW_S` before
  it) and at the end of the phase.

A release that does not come to rest within its phase (a fast release coasts for seconds) gets no
coast or drift, only how far it moved and how fast it still went at the end of the phase.

Pure: arrays in, plain data out.
"""

from __future__ import annotations

import math

import numpy as np

from core.units import MM_PER_M
from sim import profiles
from sim.physics import kuka_matrices, relative_angles

TRACE_COLUMNS = ("t_s", "x_m", "y_m", "z_m", "push", "a_rad", "b_rad", "c_rad")
"""The cell stand-in's trace: scenario time (s), RIst position (m), the Euclidean norm of the
operator's six-number wrench (N, N m; zero: nobody touches the part), RIst A B C (rad)."""

REST_SPEED_MPS = 0.001  # m/s: the TCP counts as still below this
REST_RATE_RAD_PER_S = math.radians(0.1)  # rad/s: the part counts as not turning below this
REST_HOLD_S = 1.0  # s: how long both must stay below their thresholds (longer than a hold for a
#                   sensor stall, which stops the robot for up to a few hundred ms and looks like rest)
RATE_WINDOW = 5  # cycles over which speed and rotation rate are differenced
NO_PUSH = 1e-9  # a push norm at or below this is nobody touching the part
RELEASE_WINDOW_S = 0.5  # s: the speed "at the release" is the largest in this window before it,
#                         so that a hold for a sensor stall at that instant does not read as still


def rates(trace: np.ndarray, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """TCP speed (m/s) and rotation rate (rad/s) per row, differenced over RATE_WINDOW rows."""
    n = len(trace)
    speed, rate = np.zeros(n), np.zeros(n)
    if n <= RATE_WINDOW:
        return speed, rate
    w = RATE_WINDOW
    dt = np.maximum(trace[w:, 0] - trace[:-w, 0], ts)
    speed[w:] = np.linalg.norm(trace[w:, 1:4] - trace[:-w, 1:4], axis=1) / dt
    rot = kuka_matrices(trace[:, 5:8])
    rate[w:] = relative_angles(rot[:-w], rot[w:]) / dt
    return speed, rate


def _away(trace: np.ndarray, i_ref: int, rows: slice) -> tuple[float, float]:
    """The farthest distance (mm) and angle (deg) of ``rows`` from the pose in row ``i_ref``."""
    part = trace[rows]
    if len(part) == 0:
        return 0.0, 0.0
    dist = np.linalg.norm(part[:, 1:4] - trace[i_ref, 1:4], axis=1)
    ang = relative_angles(kuka_matrices(trace[i_ref, 5:8])[0], kuka_matrices(part[:, 5:8]))
    return float(dist.max() * MM_PER_M), float(np.degrees(ang.max()))


def _distance(trace: np.ndarray, i: int, j: int) -> tuple[float, float]:
    """Distance (mm) and angle (deg) between the poses of rows i and j."""
    return _away(trace, i, slice(j, j + 1))


def release_drift(trace: np.ndarray, profile: profiles.AnyProfile, ts: float) -> dict:
    """Per release: rest time, coast and drift (see the module docstring); and the largest drift
    over the releases that came to rest as ``release_drift_mm`` / ``release_drift_deg`` (None if
    none did)."""
    releases: list[dict] = []
    if len(trace) > 1:
        speed, rate = rates(trace, ts)
        t = trace[:, 0]
        need = max(1, round(REST_HOLD_S / ts))
        for name, (a, b) in profiles.phases(profile).items():
            i0 = int(np.searchsorted(t, a))
            if i0 == 0 or i0 >= len(t) or trace[i0 - 1, 4] <= NO_PUSH or trace[i0, 4] > NO_PUSH:
                continue  # not a release: the push did not just drop to zero here
            i_end = int(np.searchsorted(t, b))  # first row after the phase
            i_rest, below = None, 0
            for i in range(i0, i_end):
                still = speed[i] < REST_SPEED_MPS and rate[i] < REST_RATE_RAD_PER_S
                below = below + 1 if still else 0
                if below >= need:
                    i_rest = i - need + 1
                    break
            before = slice(int(np.searchsorted(t, a - RELEASE_WINDOW_S)), i0 + 1)
            entry: dict = {"phase": name, "at_s": round(a, 3), "watched_s": round(float(t[i_end - 1] - a), 3),
                           "speed_at_release_mm_s": round(float(speed[before].max()) * MM_PER_M, 3),
                           "rate_at_release_deg_s": round(math.degrees(float(rate[before].max())), 4),
                           "speed_at_end_mm_s": round(float(speed[i_end - 1]) * MM_PER_M, 3),
                           "rate_at_end_deg_s": round(math.degrees(float(rate[i_end - 1])), 4)}
            moved_mm, moved_deg = _away(trace, i0, slice(i0, i_end))
            entry.update(moved_mm=round(moved_mm, 3), moved_deg=round(moved_deg, 4))
            if i_rest is None:
                entry.update(rest_after_s=None, coast_mm=None, coast_deg=None, drift_mm=None, drift_deg=None)
            else:
                coast_mm, coast_deg = _distance(trace, i0, i_rest)
                drift_mm, drift_deg = _away(trace, i_rest, slice(i_rest, i_end))
                entry.update(rest_after_s=round(float(t[i_rest] - a), 3), coast_mm=round(coast_mm, 3),
                             coast_deg=round(coast_deg, 4), drift_mm=round(drift_mm, 3),
                             drift_deg=round(drift_deg, 4))
            releases.append(entry)
    rested = [r for r in releases if r["rest_after_s"] is not None]
    return {
        "releases": releases,
        "release_drift_mm": max((r["drift_mm"] for r in rested), default=None),
        "release_drift_deg": max((r["drift_deg"] for r in rested), default=None),
        "releases_not_at_rest": len(releases) - len(rested),
    }


DRIFT_PROBLEM_MM = 5.0  # mm: more drift than this after rest is reported as a problem
DRIFT_PROBLEM_DEG = 1.0  # deg: the same for orientation


COAST_TIME_S = 2.5
"""s: a coasting part goes at most its release speed times this (the cell's admittance laws decay
with m/b of about 1.25 s or less once their damping has risen; docs/WALLS-AND-PAYLOAD.md)."""


SLOW_RELEASE_MM_S = 10.0  # mm/s: a part let go slower than this (and SLOW_RELEASE_DEG_S) was nearly still
SLOW_RELEASE_DEG_S = 2.0  # deg/s
JUDGE_AFTER_S = 3.0  # s: a nearly still part must come to rest within a phase at least this long


def should_have_rested(r: dict) -> bool:
    """Let go nearly still, watched long enough, and still not at rest."""
    return (r["rest_after_s"] is None and r["watched_s"] >= JUDGE_AFTER_S
            and r["speed_at_release_mm_s"] < SLOW_RELEASE_MM_S
            and r["rate_at_release_deg_s"] < SLOW_RELEASE_DEG_S)


def moved_too_far(r: dict) -> bool:
    """The part went farther after the release than coasting from its release speed can explain
    (plus the drift limits): something drove it after the operator let go."""
    lin = r["moved_mm"] > r["speed_at_release_mm_s"] * COAST_TIME_S + DRIFT_PROBLEM_MM
    rot = r["moved_deg"] > r["rate_at_release_deg_s"] * COAST_TIME_S + DRIFT_PROBLEM_DEG
    return lin or rot


def drift_problems(motion: dict) -> list[str]:
    """The summary's problem lines: a part that moved away from where it had come to rest after a
    release, one let go nearly still that never came to rest, or one that went farther than
    coasting explains (each the signature of uncompensated weight). Another release that never
    came to rest (a fast one coasts for seconds) is reported in the figures, not judged."""
    out = []
    limits = f"limits {DRIFT_PROBLEM_MM:g} mm, {DRIFT_PROBLEM_DEG:g} deg"
    for r in motion.get("releases", []):
        where = f"after the release at {r['at_s']:.1f} s ({r['phase']})"
        if r["rest_after_s"] is not None and (r["drift_mm"] > DRIFT_PROBLEM_MM
                                              or r["drift_deg"] > DRIFT_PROBLEM_DEG):
            out.append(f"{where} the part drifted {r['drift_mm']:.1f} mm, {r['drift_deg']:.2f} deg from "
                       f"where it came to rest ({limits}): uncompensated weight?")
        elif should_have_rested(r):
            out.append(f"{where} the part, let go nearly still ({r['speed_at_release_mm_s']:.1f} mm/s, "
                       f"{r['rate_at_release_deg_s']:.2f} deg/s), did not come to rest in "
                       f"{r['watched_s']:.1f} s: it moved {r['moved_mm']:.1f} mm, {r['moved_deg']:.2f} deg: "
                       "uncompensated weight?")
        elif moved_too_far(r):
            out.append(f"{where} the part moved {r['moved_mm']:.1f} mm, {r['moved_deg']:.2f} deg, more than "
                       f"coasting from {r['speed_at_release_mm_s']:.1f} mm/s, "
                       f"{r['rate_at_release_deg_s']:.2f} deg/s explains ({limits} beyond that)"
                       + ("" if r["rest_after_s"] is not None else ", and did not come to rest")
                       + ": uncompensated weight?")
    return out


def drift_rows(motion: dict) -> list[tuple[str, str]]:
    """Rows (what, figure) for the person-readable summary: the largest drift after a release."""
    n = len(motion.get("releases", []))
    if n == 0:
        return []
    rested = n - motion.get("releases_not_at_rest", 0)
    if motion.get("release_drift_mm") is None:
        return [("drift after release", f"not measured: none of {n} release(s) came to rest in its phase")]
    return [("drift after release",
             f"max {motion['release_drift_mm']:.2f} mm, {motion['release_drift_deg']:.3f} deg "
             f"after rest ({rested} of {n} release(s) came to rest)")]
