"""`hrc plot`: each axis is the robot's own (rx is a rotation about base x, KUKA's C at the cell's
start pose, not A, which turns about z), in the commands' frame (issue 19)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from core.vectors import AXES
from hrc.tools.plot import extract


def _states(abcs: list[tuple[float, float, float]]) -> list[tuple[str, bytes, int]]:
    return [("hrc.RobotState", json.dumps({"pose": [1.2, 0.0, 1.2, *abc]}).encode(), i * 4_000_000)
            for i, abc in enumerate(abcs)]


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


ANGLES = [0.0, 0.05, 0.1, 0.2]


@pytest.mark.parametrize(("axis", "abc_of"), [
    # the cell's start pose is A 0, B 0, C 180 deg: R = Rz(A) Ry(B) Rx(C); a turn d about base x
    # makes Rx(d) Rx(pi) = Rx(pi + d): C goes on past 180 (and wraps to -180); about z: A = d
    ("rx", lambda d: (0.0, 0.0, _wrap(math.pi + d))),
    ("rz", lambda d: (d, 0.0, math.pi)),
])
def test_a_rotation_about_one_base_axis_is_plotted_on_that_axis_only(axis: str, abc_of: object) -> None:
    records = _states([abc_of(d) for d in ANGLES])  # type: ignore[operator]
    got = extract(records, AXES.index(axis)).pose
    assert got == pytest.approx(ANGLES, abs=1e-9)
    for other in {"rx", "ry", "rz"} - {axis}:
        assert extract(records, AXES.index(other)).pose == pytest.approx([0.0] * len(ANGLES), abs=1e-9)


def test_a_translation_axis_is_the_pose_itself() -> None:
    records = [("hrc.RobotState", json.dumps({"pose": [1.2 + d, 0.0, 1.2, 0.0, 0.0, math.pi]}).encode(), 0)
               for d in ANGLES]
    assert extract(records, 0).pose == pytest.approx([1.2 + d for d in ANGLES])


@pytest.mark.slow
def test_rx_of_a_tilt_run_is_the_robots_turn_about_base_x_in_its_own_trace(tmp_path: Path) -> None:
    import numpy as np

    from hrc.tools.plot import read_recording
    from sim.cell import read_trace
    from sim.physics import kuka_matrix
    from tests.procs import run

    out = tmp_path / "run"
    res = run("hrc", "up", "--scenario", "tilt", "--out", str(out), "--summary", str(out / "s.json"),
              "--quiet", timeout=300)
    s = json.loads((out / "s.json").read_text())
    assert s["cycles"] > 0 and s["recording"], res.stdout + res.stderr
    assert [Path(p).name for p in s["plots"]] == ["figure.png", "figure-rz.png"]  # rx first, then rz
    trace = read_trace(out / "robot-trace.csv")  # RSol A B C in deg, columns 11-13: the robot's own
    r0 = kuka_matrix(np.radians(trace[0, 11:14]))

    def turn_about_x(abc_deg: np.ndarray) -> float:  # the x component of the rotation vector R R0^T
        r = kuka_matrix(np.radians(abc_deg)) @ r0.T
        angle = math.acos(max(-1.0, min(1.0, (np.trace(r) - 1) / 2)))
        axis_x = (r[2, 1] - r[1, 2]) / (2 * math.sin(angle)) if angle > 1e-9 else 0.0
        return angle * axis_x

    expected = np.array([turn_about_x(row) for row in trace[:, 11:14]])
    assert np.abs(expected).max() > math.radians(3)  # the tilt turned it about x
    rx = read_recording(Path(s["recording"]), AXES.index("rx"))
    t_pose = np.asarray(rx.pose_t) / 1e9
    # at the robot's cycle times, the plot's rx (from the recorded states) is the trace's turn about x
    got = np.interp(trace[:, 0], t_pose, np.asarray(rx.pose) - rx.pose[0])
    inside = (trace[:, 0] > t_pose[0] + 0.1) & (trace[:, 0] < t_pose[-1] - 0.1)
    assert np.abs(got[inside] - expected[inside]).max() < math.radians(0.5)
