"""The paper's simulation (Sec. 4.1, Fig. 8): the models on one scripted force, open loop.

Equal initial coefficients (Table 1 in SI, core.params.paper_preset); the same force profile into
each model; figures per phase (metrics.py) and the paper's three claims beside ours.
"""

from __future__ import annotations

from collections.abc import Sequence

import msgspec

from core.admittance import MODELS
from core.params import ModelParams, paper_preset
from hrc.experiments import metrics
from hrc.experiments.loop import Trace, open_loop
from sim import profiles

# The paper's claims (Sec. 4.2 and abstract), as relative changes.
PAPER_ACCEL_SPEED_VS_FIXED = 0.158
PAPER_REVERSAL_EFFICIENCY_VS_FIXED = 0.250
PAPER_STOP_TIME_VS_REFERENCE = -0.288


class Claim(msgspec.Struct, frozen=True, kw_only=True):
    """One of the paper's comparative claims beside our figure for it."""

    name: str
    comparison: str  # "proposed vs fixed" ...
    paper: float  # relative change the paper reports
    ours: float | None  # our relative change (None if a metric is undefined)
    metric: str  # the metric compared, as named in the per-model results
    definition: str


def model_metrics(
    trace: Trace, phases: dict[str, tuple[float, float]], v_reverse_ref: float, v_stop: float = metrics.V_STOP
) -> dict[str, float | None]:
    """Every per-model figure of the paper experiment (definitions in docs/EXPERIMENTS.md)."""
    t, v, x = trace.t, trace.v, trace.x
    acc = phases[profiles.ACCELERATION]
    const = phases[profiles.CONSTANT]
    stop = phases[profiles.STOPPING]
    rev = phases[profiles.REVERSAL]
    push = (acc[0], const[1])
    return {
        "accel_mean_speed_mps": metrics.mean_speed(t, v, acc),
        "accel_end_speed_mps": metrics.end_speed(t, v, acc),
        "push_mean_speed_mps": metrics.mean_speed(t, v, push),
        "constant_end_speed_mps": metrics.end_speed(t, v, const),
        "stop_time_s": metrics.stop_time(t, v, stop, v_stop),
        "stop_distance_m": metrics.stop_distance(t, x, stop),
        "reversal_mean_speed_mps": metrics.mean_speed(t, v, rev),
        "reversal_rise_time_s": metrics.rise_time(t, v, rev, -metrics.RISE_FRACTION * v_reverse_ref),
        "reversal_end_speed_mps": metrics.end_speed(t, v, rev),
        "b_min": float(trace.b.min()),
        "b_max": float(trace.b.max()),
        "m_min": float(trace.m.min()),
        "m_max": float(trace.m.max()),
    }


def _rise_efficiency(ours: float | None, base: float | None) -> float | None:
    """A shorter rise time is more efficient: base / ours - 1."""
    if ours is None or base is None or ours <= 0:
        return None
    return base / ours - 1.0


SUBJECTS: tuple[str, ...] = ("proposed",)
"""The models the paper's claims are checked for: the paper's own only. The project's guarded model
gets the same comparisons apart (``project_models`` in the results), never beside the paper's figure:
the paper claims nothing about it."""
PROJECT_MODELS: tuple[str, ...] = ("guarded",)


CLAIMS: tuple[tuple[str, str, float, str, str], ...] = (
    # (claim, against, the paper's figure, our metric, how ours is measured)
    ("acceleration-phase speed", "fixed", PAPER_ACCEL_SPEED_VS_FIXED, "accel_mean_speed_mps",
     "mean |v| while the push ramps up"),
    ("reversal dynamic efficiency", "fixed", PAPER_REVERSAL_EFFICIENCY_VS_FIXED, "reversal_mean_speed_mps",
     "mean |v| while the reverse force acts"),
    ("reversal dynamic efficiency (rise)", "fixed", PAPER_REVERSAL_EFFICIENCY_VS_FIXED,
     "reversal_rise_time_s", "fixed / model time to 63.2 % of the fixed model's reverse speed, - 1"),
    ("stopping time", "reference", PAPER_STOP_TIME_VS_REFERENCE, "stop_time_s",
     "release until |v| stays below V_STOP"),
    ("stopping time", "fixed", PAPER_STOP_TIME_VS_REFERENCE, "stop_time_s",
     "the conclusion's 'at least 28.8 % ... compared to other models'"),
)
"""The paper's three claims as the comparisons that check them, in the order they are reported."""


def claims(per_model: dict[str, dict[str, float | None]],
           subjects: tuple[str, ...] = SUBJECTS) -> list[Claim]:
    """The paper's three claims with our figures, for each subject model in the run."""

    def ours(metric: str, a: str, b: str) -> float | None:
        if a not in per_model or b not in per_model:
            return None
        if metric == "reversal_rise_time_s":  # a shorter rise is the gain: base / ours - 1
            return _rise_efficiency(per_model[a][metric], per_model[b][metric])
        return metrics.relative_change(per_model[a][metric], per_model[b][metric])

    return [Claim(name=name, comparison=f"{who} vs {against}", paper=paper, ours=ours(metric, who, against),
                  metric=metric, definition=definition)
            for who in subjects if who in per_model
            for name, against, paper, metric, definition in CLAIMS]


def run(
    models: Sequence[str] = MODELS,
    discretisation: str = "euler",
    profile: profiles.Profile | None = None,
    v_stop: float = metrics.V_STOP,
    params: dict[str, ModelParams] | None = None,
) -> tuple[dict, dict[str, Trace]]:
    """Run the Fig. 8 comparison; returns (results as plain data, traces per model)."""
    prof = profile or profiles.fig8()
    ph = profiles.phases(prof)
    for needed in profiles.FIG8_PHASES:
        if needed not in ph:
            raise ValueError(f"profile lacks the {needed!r} phase")
    chosen = params or {m: paper_preset(m, discretisation) for m in models}
    traces: dict[str, Trace] = {}
    per_model: dict[str, dict[str, float | None]] = {}
    for name, p in chosen.items():
        ax = p.axes[prof.axis]
        reverse_force = abs(min(s.force for s in prof.steps if s.name == profiles.REVERSAL))
        # the speed the fixed model settles at under the reverse force: the same target for all
        v_ref = max(reverse_force - ax.deadband, 0.0) / ax.b_d
        tr = open_loop(p, prof)
        traces[name] = tr
        per_model[name] = model_metrics(tr, ph, v_ref, v_stop)
        per_model[name]["reversal_reference_speed_mps"] = v_ref
    result = {
        "experiment": "paper",
        "params": {name: msgspec.to_builtins(p) for name, p in chosen.items()},
        "profile": {
            "definition": msgspec.to_builtins(prof),
            "duration_s": profiles.duration(prof),
            "phases": {k: list(v) for k, v in ph.items()},
        },
        "settings": {"v_stop_mps": v_stop, "loop": "open (scripted force, as the paper's Fig. 8)"},
        "models": per_model,
        "claims": [msgspec.to_builtins(c) for c in claims(per_model)],
        # the project's own models on the same metrics: no paper figure beside them
        "project_models": [{k: v for k, v in msgspec.to_builtins(c).items() if k != "paper"}
                           for c in claims(per_model, PROJECT_MODELS)],
    }
    return result, traces
