"""Cost per call of the per-cycle laws: wall_steps (supervisor) and external_wrench (controller).

Command: .venv/bin/python -m bench.bench_walls_payload [--calls N]
Prints the machine, then per case the median, p99 and max of batches of calls, in microseconds per
call (each batch times 100 calls, so timer overhead is negligible). The budget is one 4 ms cycle.
"""

from __future__ import annotations

import argparse
import datetime
import math
import os
import platform
import time
from collections.abc import Callable

import numpy as np

from core.frames import abc_to_matrix, apply_increment
from core.payload import PayloadParams, external_wrench, identify, wrench_of_payload
from core.units import NS_PER_US
from core.walls import WallAxis, WallParams, orientation_coordinates, wall_steps

BATCH = 100


def measure(fn: Callable[[], object], calls: int) -> tuple[float, float, float]:
    """Median, p99 and max of the per-call time (us) over batches of BATCH calls."""
    for _ in range(BATCH):
        fn()  # warm up
    per_call = []
    for _ in range(max(1, calls // BATCH)):
        t0 = time.perf_counter_ns()
        for _ in range(BATCH):
            fn()
        per_call.append((time.perf_counter_ns() - t0) / BATCH / NS_PER_US)
    a = np.array(per_call)
    return float(np.median(a)), float(np.percentile(a, 99)), float(a.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=100_000, help="calls per case")
    args = ap.parse_args()

    deg = math.pi / 180.0
    pos_ax = WallAxis(lo=-0.3, hi=0.3, margin=0.1, h=0.02)
    rot_ax = WallAxis(lo=-15 * deg, hi=15 * deg, margin=5 * deg, h=1 * deg)
    params = WallParams(position=(pos_ax,) * 3, orientation=(rot_ax,) * 3, centre_abc=(0.1, 0.0, 3.1))
    delta = (0.0008, -0.0005, 0.0002, 0.0004, -0.0003, 0.0002)
    inside = ((0.1, 0.0, -0.1), (0.05, -0.02, 0.01))
    between = ((0.32, 0.0, -0.35), (16 * deg, -0.02, 17 * deg))
    abc = (0.3, -0.2, 2.9)

    payload = PayloadParams(mass=40.0, com=(0.9, 0.05, 0.1), force_offset=(3.0, -2.0, 5.0))
    r = abc_to_matrix(abc)
    f_s, t_s = wrench_of_payload(r, payload)
    f_s = (f_s[0] + 10.0, f_s[1], f_s[2])
    r_list = r.tolist()
    rng = np.random.default_rng(0)
    rots = [abc_to_matrix(rng.uniform(-1.0, 1.0, 3)) for _ in range(8)]
    samples = [(*wrench_of_payload(rot, payload), rot) for rot in rots]

    cases: list[tuple[str, Callable[[], object], int]] = [
        ("wall_steps, all six inside", lambda: wall_steps(*inside, delta, params), args.calls),
        ("wall_steps, between walls (attenuating)", lambda: wall_steps(*between, delta, params), args.calls),
        ("orientation_coordinates(abc, centre)", lambda: orientation_coordinates(abc, params.centre_abc),
         args.calls),
        ("external_wrench, R as numpy 3x3", lambda: external_wrench(f_s, t_s, r, payload), args.calls),
        ("external_wrench, R as nested lists", lambda: external_wrench(f_s, t_s, r_list, payload),
         args.calls),
        ("abc_to_matrix (numpy out)", lambda: abc_to_matrix(abc), args.calls),
        ("apply_increment(abc, d)", lambda: apply_increment(abc, delta[3:]), args.calls),
        ("identify, 8 samples (offline)", lambda: identify(samples), max(BATCH, args.calls // 100)),
    ]  # fmt: skip

    print(f"date {datetime.date.today().isoformat()}  machine {platform.machine()}  nproc {os.cpu_count()}  "
          f"python {platform.python_version()}  numpy {np.__version__}")  # fmt: skip
    print(f"{'case':44s} {'median us':>10s} {'p99 us':>10s} {'max us':>10s}")
    for name, fn, calls in cases:
        med, p99, mx = measure(fn, calls)
        print(f"{name:44s} {med:10.2f} {p99:10.2f} {mx:10.2f}")


if __name__ == "__main__":
    main()
