"""The calibration diagram (Sec. 2.2, Fig. 4/7), computed instead of felt.

Sweep the fixed model over a grid of damping b and time constant m/b, let the closed-loop operator
drag the load at every point, mark the points that tremble (metrics.trembles), draw the
calibration line (the boundary above the topmost trembling point of each b column), and read a
damping band [b_min, b_max] for an operating point off it with the rule in ``suggest_band``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import msgspec
import numpy as np

from core.params import AxisParams, ModelParams, paper_preset
from hrc.experiments import metrics
from hrc.experiments.robustness import STIFF_ARM, DragTask, drag
from sim.operator import OperatorParams
from sim.plant import PlantParams

COARSE_B: tuple[float, ...] = (25.0, 40.0, 60.0, 90.0, 130.0, 200.0, 300.0)
"""N s/m: the default damping sweep (7 columns)."""
COARSE_RATIO: tuple[float, ...] = (0.1, 0.2, 0.35, 0.5, 0.75, 1.0, 1.5)
"""s: the default m/b sweep (7 rows)."""
MARGIN = 0.2
"""A point is usable for the band only if its m/b is at least 20 % above the calibration line."""
BAND_POINTS = 400
"""Resolution of the scan along the acceleration and deceleration lines in suggest_band."""


def fine_grid(n_b: int = 25, n_ratio: int = 25) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A log-spaced grid over the same ranges as the coarse one (--fine)."""
    bs = np.geomspace(COARSE_B[0], COARSE_B[-1], n_b)
    rs = np.geomspace(COARSE_RATIO[0], COARSE_RATIO[-1], n_ratio)
    return tuple(float(b) for b in bs), tuple(float(r) for r in rs)


def fixed_params(b: float, ratio: float, discretisation: str = "euler") -> ModelParams:
    """The paper preset's fixed model with b_d = b and m_d = ratio * b on every axis."""
    base = paper_preset("fixed", discretisation)
    ax = msgspec.structs.replace(
        base.axes[0], b_d=b, m_d=ratio * b, b_min=min(b, base.axes[0].b_min), b_max=max(b, base.axes[0].b_max)
    )
    return msgspec.structs.replace(base, axes=(ax,) * 6)


def sweep(
    bs: Sequence[float] = COARSE_B,
    ratios: Sequence[float] = COARSE_RATIO,
    discretisation: str = "euler",
    task: DragTask | None = None,
    operator: OperatorParams = STIFF_ARM,
    plant: PlantParams | None = None,
    progress: Callable[[int, int], None] | None = None,
    noise_n: float = 0.0,
    seed: int = 0,
) -> dict:
    """Tremble index and verdict at every (b, m/b); ``progress(done, total)`` after each run."""
    job = task or DragTask()
    plant_p = plant or PlantParams()
    n_b, n_r = len(bs), len(ratios)
    index = np.full((n_r, n_b), math.nan)
    diverged = np.zeros((n_r, n_b), dtype=bool)
    total = n_b * n_r
    done = 0
    for j, b in enumerate(bs):
        for i, r in enumerate(ratios):
            p = fixed_params(b, r, discretisation)
            tr = drag(p, job, operator, plant_p, noise_n, seed)
            index[i, j] = metrics.tremble_index(tr.v_meas, p.cycle_s)
            diverged[i, j] = tr.diverged
            done += 1
            if progress is not None:
                progress(done, total)
    unstable = np.array(
        [[metrics.trembles(index[i, j], bool(diverged[i, j])) for j in range(n_b)] for i in range(n_r)]
    )
    return {
        "b": list(bs),
        "ratio": list(ratios),
        "tremble_index_mps": index.tolist(),
        "diverged": diverged.tolist(),
        "trembles": unstable.tolist(),
        "line": calibration_line(bs, ratios, unstable),
        "operator": msgspec.to_builtins(operator),
        "plant": msgspec.to_builtins(plant_p),
        "task": msgspec.to_builtins(job) | {"duration_s": job.duration_s},
        "discretisation": discretisation,
        "settings": {
            "tremble_band_hz": list(metrics.TREMBLE_BAND_HZ),
            "tremble_threshold_mps": metrics.TREMBLE_THRESHOLD,
            "sensor_noise_std_n": noise_n,
            "seed": seed,
        },
    }


def calibration_line(
    bs: Sequence[float], ratios: Sequence[float], unstable: np.ndarray
) -> list[float | None]:
    """Per b column, the m/b of the calibration line: the geometric mean of the topmost trembling
    ratio and the next one above it; 0 if nothing trembles, None if even the top ratio does."""
    line: list[float | None] = []
    for j in range(len(bs)):
        rows = np.nonzero(unstable[:, j])[0]
        if rows.size == 0:
            line.append(0.0)
        elif rows[-1] == len(ratios) - 1:
            line.append(None)
        else:
            top = int(rows[-1])
            line.append(math.sqrt(ratios[top] * ratios[top + 1]))
    return line


def line_words(r: float | None, top_ratio: float) -> str:
    """One column of the calibration line in words: its m/b, or what the sweep found instead."""
    if r is None:
        return f"trembles at every m/b swept (line above {top_ratio:.3g} s)"
    if r == 0.0:
        return "stable at every m/b swept"
    return f"{r:.3g} s"


def line_at(b: float, bs: Sequence[float], line: Sequence[float | None]) -> float:
    """The calibration line's m/b at damping ``b``, linear in log b between columns, held beyond
    the ends; an all-trembling column counts as infinite."""
    vals = np.array([math.inf if v is None else v for v in line])
    lb = np.log(np.asarray(bs, dtype=float))
    x = math.log(b)
    if x <= lb[0]:
        return float(vals[0])
    if x >= lb[-1]:
        return float(vals[-1])
    k = int(np.searchsorted(lb, x)) - 1
    w = (x - lb[k]) / (lb[k + 1] - lb[k])
    lo, hi = vals[k], vals[k + 1]
    if math.isinf(lo) or math.isinf(hi):
        return math.inf
    return float(lo + w * (hi - lo))


def decel_ratio(b: float, axis: AxisParams) -> float:
    """m/b along the proposed model's deceleration (OB) line: (m_d / b_d) Lambda(b) (eq. 8, 10)."""
    lam = 1.0 - axis.alpha * (1.0 - math.exp(-axis.phi * (b - axis.b_d)))
    return axis.m_d / axis.b_d * lam


def suggest_band(cal: dict, axis: AxisParams, margin: float = MARGIN) -> dict:
    """[b_min, b_max] for the operating point (b_d, m_d/b_d) of ``axis``, read off the diagram.

    Rule: the proposed model accelerates along m/b = m_d/b_d at falling b (eq. 8 with Gamma ~ 0)
    and decelerates along m/b = (m_d/b_d) Lambda(b) at rising b (eq. 8, 10). b_min is the lowest b
    down to which the acceleration line stays ``margin`` above the calibration line; b_max the
    highest b (within the sweep) up to which the deceleration line does. Nothing is suggested if
    the operating point itself is not above the line with that margin.
    """
    bs, line = cal["b"], cal["line"]
    r_d = axis.m_d / axis.b_d
    ok = lambda b, r: r >= (1.0 + margin) * line_at(b, bs, line)  # noqa: E731
    out: dict = {"operating_point": {"b_d": axis.b_d, "m_d": axis.m_d, "ratio": r_d}, "margin": margin}
    if not ok(axis.b_d, r_d):
        out |= {
            "ok": False,
            "b_min": None,
            "b_max": None,
            "reason": "the operating point is not above the calibration line with the margin",
        }
        return out
    b_min = axis.b_d
    for b in np.geomspace(axis.b_d, bs[0], BAND_POINTS)[1:]:
        if not ok(float(b), r_d):
            break
        b_min = float(b)
    b_max = axis.b_d
    for b in np.geomspace(axis.b_d, max(bs[-1], axis.b_d), BAND_POINTS)[1:]:
        if not ok(float(b), decel_ratio(float(b), axis)):
            break
        b_max = float(b)
    out |= {
        "ok": True,
        "b_min": b_min,
        "b_max": b_max,
        "b_min_at_sweep_edge": math.isclose(b_min, bs[0]),
        "b_max_at_sweep_edge": math.isclose(b_max, bs[-1]),
    }
    return out
