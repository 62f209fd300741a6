"""The paper's robustness test (Sec. 4.2, Fig. 11), closed loop: coefficients in the unstable region.

Every model starts from the paper's "unstable" initial coefficients (m_d = 25 kg, b_d = 50 N s/m,
core.params.unstable_preset) and drags the load there and back with a stiff operator arm on a
robot with tracking delay (sim/operator.py, sim/plant.py). We measure how much each one trembles
(metrics.tremble_index) and whether the drag still ends where the operator meant it to.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import msgspec
import numpy as np

from core.admittance import MODELS
from core.params import ModelParams, paper_preset, unstable_preset
from core.units import MM_PER_M
from hrc.experiments import metrics
from hrc.experiments.loop import Trace, closed_loop
from sim.operator import OperatorParams, drag_duration, drag_goal
from sim.plant import PlantParams

STIFF_ARM = OperatorParams(k_h=2000.0)
"""The operator of the closed-loop experiments: a braced arm (the "inflexible behaviour" that the
paper says makes low coefficients tremble), 2 kg hand, 20 N s/m arm damping."""

ARRIVAL_TOLERANCE = 0.02
"""m: the drag counts as completed if the robot ends within 2 cm of the operator's goal."""

HOLD_GRACE_S = 0.25
"""s: residual motion is measured from this long after the goal stops moving."""

PRESETS: dict[str, Callable[[str, str], ModelParams]] = {"unstable": unstable_preset, "paper": paper_preset}


class DragTask(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The operator's task: move ``distance`` m in ``move_s`` s, dwell, come back, settle."""

    distance: float = 0.3
    move_s: float = 2.0
    start_s: float = 0.5
    dwell_s: float = 1.0
    back: bool = True
    settle_s: float = 1.0

    @property
    def duration_s(self) -> float:
        return drag_duration(self.move_s, self.start_s, self.dwell_s, self.back, self.settle_s)

    def still_spans(self, grace_s: float = HOLD_GRACE_S) -> list[tuple[float, float]]:
        """The intervals in which the goal stands still (after each move, from ``grace_s`` on)."""
        first = self.start_s + self.move_s
        spans = [(first + grace_s, first + self.dwell_s + (0.0 if self.back else self.settle_s))]
        if self.back:
            second = first + self.dwell_s + self.move_s
            spans.append((second + grace_s, second + self.settle_s))
        return [s for s in spans if s[1] > s[0]]


def sensor_noise(std_n: float, seed: int, n: int, ts: float) -> Callable[[float], float] | None:
    """White Gaussian force noise (N, std ``std_n``) added to the sensor, reproducible by ``seed``."""
    if std_n <= 0:
        return None
    samples = np.random.default_rng(seed).normal(0.0, std_n, n + 1)
    return lambda t: float(samples[min(round(t / ts), n)])


def drag(
    params: ModelParams,
    task: DragTask,
    operator: OperatorParams,
    plant: PlantParams,
    noise_n: float = 0.0,
    seed: int = 0,
) -> Trace:
    """One closed-loop drag of ``task`` on axis x, optionally with sensor noise."""
    goal = drag_goal(task.distance, task.move_s, task.start_s, task.dwell_s, task.back)
    n = int(task.duration_s / params.ts) + 1
    return closed_loop(
        params, goal, task.duration_s, operator, plant, disturbance=sensor_noise(noise_n, seed, n, params.ts)
    )


def run_metrics(trace: Trace, ts: float, task: DragTask) -> dict[str, float | bool | None]:
    """Trembling and task figures of one closed-loop run (docs/EXPERIMENTS.md)."""
    ti = metrics.tremble_index(trace.v_meas, ts)
    end_error = float(abs(trace.x_meas[-1] - trace.goal[-1])) if trace.t.size else None
    return {
        "tremble_index_mps": ti,
        "tremble_p2p_mps": metrics.tremble_p2p(trace.v_meas, ts),
        "dominant_hz": metrics.dominant_hz(trace.v_meas, ts),
        "trembles": metrics.trembles(ti, trace.diverged),
        "diverged": trace.diverged,
        "sway_rms_mps": metrics.hold_rms(trace.t, trace.v_meas, task.still_spans()),
        "max_speed_mps": float(np.max(np.abs(trace.v_meas))) if trace.t.size else None,
        "max_force_n": float(np.max(np.abs(trace.f_raw))) if trace.t.size else None,
        "end_error_m": end_error,
        "completed": (not trace.diverged) and end_error is not None and end_error <= ARRIVAL_TOLERANCE,
        "b_min": float(trace.b.min()),
        "b_max": float(trace.b.max()),
        "m_min": float(trace.m.min()),
        "m_max": float(trace.m.max()),
    }


def run(
    models: Sequence[str] = MODELS,
    discretisation: str = "euler",
    preset: str = "unstable",
    task: DragTask | None = None,
    operator: OperatorParams = STIFF_ARM,
    plant: PlantParams | None = None,
    noise_n: float = 0.0,
    seed: int = 0,
) -> tuple[dict, dict[str, Trace]]:
    """Each model drags the load from the chosen preset; returns (results, traces per model)."""
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}, expected one of {tuple(PRESETS)}")
    job = task or DragTask()
    chosen = {m: PRESETS[preset](m, discretisation) for m in models}
    plant_p = plant or PlantParams()
    traces: dict[str, Trace] = {}
    per_model: dict[str, dict] = {}
    for name, p in chosen.items():
        tr = drag(p, job, operator, plant_p, noise_n, seed)
        traces[name] = tr
        per_model[name] = run_metrics(tr, p.ts, job)
    ranking = sorted(
        per_model, key=lambda n: (not per_model[n]["diverged"], -per_model[n]["tremble_index_mps"])
    )
    result = {
        "experiment": "robustness",
        "preset": preset,
        "params": {name: msgspec.to_builtins(p) for name, p in chosen.items()},
        "operator": msgspec.to_builtins(operator),
        "plant": msgspec.to_builtins(plant_p),
        "task": msgspec.to_builtins(job) | {"duration_s": job.duration_s},
        "settings": {
            "tremble_band_hz": list(metrics.TREMBLE_BAND_HZ),
            "tremble_threshold_mps": metrics.TREMBLE_THRESHOLD,
            "arrival_tolerance_m": ARRIVAL_TOLERANCE,
            "sensor_noise_std_n": noise_n,
            "seed": seed,
        },
        "models": per_model,
        "most_trembling_first": ranking,
    }
    return result, traces


def stiffness_sweep(
    stiffnesses: Sequence[float],
    models: Sequence[str] = MODELS,
    discretisation: str = "euler",
    preset: str = "unstable",
    task: DragTask | None = None,
    operator: OperatorParams = STIFF_ARM,
    plant: PlantParams | None = None,
    noise_n: float = 0.0,
    seed: int = 0,
) -> tuple[dict, dict[float, dict[str, Trace]]]:
    """``run`` at every operator arm stiffness (N/m); results carry the flat list ``runs``."""
    if not stiffnesses or not all(math.isfinite(k) and k >= 0 for k in stiffnesses):
        raise ValueError(f"stiffnesses must be finite and >= 0, got {stiffnesses!r}")
    runs: list[dict] = []
    by_k: dict[str, dict] = {}
    traces: dict[float, dict[str, Trace]] = {}
    result: dict = {}
    for k in stiffnesses:
        arm = msgspec.structs.replace(operator, k_h=float(k))
        result, traces[k] = run(models, discretisation, preset, task, arm, plant, noise_n, seed)
        by_k[f"{k:g}"] = {"models": result["models"], "most_trembling_first": result["most_trembling_first"]}
        for name, m in result["models"].items():
            runs.append(
                {
                    "model": name,
                    "stiffness_n_per_m": float(k),
                    "tremble_p2p_mm_s": m["tremble_p2p_mps"] * MM_PER_M,
                    "max_mass_kg": m["m_max"],
                    "diverged": m["diverged"],
                    "tremble_index_mm_s": m["tremble_index_mps"] * MM_PER_M,
                    "completed": m["completed"],
                    "end_error_mm": None if m["end_error_m"] is None else m["end_error_m"] * MM_PER_M,
                }
            )
    out = {key: val for key, val in result.items() if key not in ("models", "most_trembling_first")}
    out["operator"] = msgspec.to_builtins(operator) | {"k_h": "swept: see stiffnesses_n_per_m"}
    out["stiffnesses_n_per_m"] = [float(k) for k in stiffnesses]
    out["settings"] = out["settings"] | {"tremble_p2p_definition": metrics.TREMBLE_P2P_DEFINITION}
    out["runs"] = runs
    out["by_stiffness"] = by_k
    return out, traces
