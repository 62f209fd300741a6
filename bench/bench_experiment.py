"""How much faster than real time the experiments simulate.

Command: .venv/bin/python -m bench.bench_experiment [--repeat N]
Prints, for the paper experiment (open loop, three models) and the robustness experiment (closed
loop, three models), the simulated time, the wall time (median of N repeats) and their ratio, and
the wall time of one calibration point. Figures in bench/RESULTS.md.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time

from core.units import US_PER_S
from hrc.experiments import calibrate, paper, robustness
from sim import profiles


def _time(fn, repeat: int) -> float:
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - t0)
    return statistics.median(walls)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"python {platform.python_version()}, {platform.machine()}, {platform.system()}")
    ts = 0.004
    prof = profiles.fig8()
    sim_paper = 3 * profiles.duration(prof)
    wall = _time(lambda: paper.run(profile=prof), args.repeat)
    steps = sim_paper / ts
    print(
        f"paper (open loop, 3 models): simulated {sim_paper:.1f} s in {wall:.3f} s wall -> "
        f"{sim_paper / wall:.0f}x real time, {wall / steps * US_PER_S:.1f} us per model step"
    )
    task = robustness.DragTask()
    sim_rob = 3 * task.duration_s
    wall = _time(lambda: robustness.run(task=task), args.repeat)
    steps = sim_rob / ts
    print(
        f"robustness (closed loop, 3 models): simulated {sim_rob:.1f} s in {wall:.3f} s wall -> "
        f"{sim_rob / wall:.0f}x real time, {wall / steps * US_PER_S:.1f} us per closed-loop step"
    )
    wall = _time(lambda: calibrate.sweep([120.0], [1.25]), args.repeat)
    n = len(calibrate.COARSE_B) * len(calibrate.COARSE_RATIO)
    print(
        f"calibrate: {wall:.3f} s per grid point (simulated {task.duration_s:.1f} s, "
        f"{task.duration_s / wall:.0f}x real time); default {n}-point sweep ~ {n * wall:.0f} s, "
        f"--fine 625 points ~ {625 * wall:.0f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
