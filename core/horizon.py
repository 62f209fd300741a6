"""An approval's horizon: where a plan of steps and the braking ramp after it can take the robot.

An approval says: execute ``step`` for ``hold`` cycles (this IPOC and the next ``hold - 1``), then
brake (core.limits.brake3: each step shortened by ``lim`` until rest). All those steps point the
same way, so along every position axis the path is monotone and its end is the furthest point:
the plan stays within the outer walls if its end does. Orientation coordinates are checked at the
end of the same rotation (the steps share one axis, so their rotations add exactly). ``margin``
keeps the end that far inside the outer wall, for the few cycles a late approval may be executed
one cycle later than planned (at most ``2 lim`` each). Pure, no I/O.
"""

from __future__ import annotations

from core.frames import exp9, log9, mul9
from core.limits import braking_length, norm3
from core.vectors import Vec3, Vec6, all_finite
from core.walls import WallAxis, WallParams


def travel(step: Vec3, hold: int, lim: float) -> Vec3:
    """Displacement of ``hold`` cycles at ``step`` followed by braking at ``lim`` to rest."""
    n = norm3(step)
    if n == 0.0:
        return (0.0, 0.0, 0.0)
    k = hold + braking_length(n, lim) / n
    return (step[0] * k, step[1] * k, step[2] * k)


def _within(start: float, end: float, axis: WallAxis, margin: float) -> bool:
    """``end`` within the outer walls less ``margin``, or not further out than ``start`` already is."""
    upper = max(axis.hi + axis.margin - margin, start)
    lower = min(axis.lo - axis.margin + margin, start)
    return lower <= end <= upper


def plan_within(
    pos: Vec3, rotvec: Vec3, step: Vec6, hold: int, lim_t: float, lim_r: float,
    params: WallParams, margin_t: float, margin_r: float,
) -> bool:
    """True if ``hold`` cycles of ``step`` then braking keep every coordinate within the outer walls.

    ``pos`` is the position before the first step (m), ``rotvec`` the orientation coordinates there
    (core.walls.orientation_coordinates). A coordinate already beyond the wall may only come back.
    """
    if not (all_finite(pos) and all_finite(rotvec) and all_finite(step)):
        return False
    t = travel((step[0], step[1], step[2]), hold, lim_t)
    for i in range(3):
        if not _within(pos[i], pos[i] + t[i], params.position[i], margin_t):
            return False
    r = travel((step[3], step[4], step[5]), hold, lim_r)
    if r == (0.0, 0.0, 0.0):
        return True
    end = log9(mul9(exp9(*r), exp9(*rotvec)))
    return all(_within(rotvec[i], end[i], params.orientation[i], margin_r) for i in range(3))
