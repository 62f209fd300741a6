"""Simulation loops shared by the experiments: open loop (scripted force) and closed loop (operator arm).

Both run one admittance model (core.admittance) on a single axis for a whole scenario and return
a :class:`Trace` of plain numpy arrays. In the closed loop every cycle k is, in order:

1. the operator arm integrates to t(k) against the robot's measured position and gives the grip force;
2. the model steps on that force (the other five axes get zero) and gives its displacement increment;
3. the plant takes the increment and gives the measured position the operator feels next cycle.

A run that leaves the plausible range (|measured velocity| above ``V_DIVERGED``) is stopped early
and flagged ``diverged``; that is the "out of control" the paper reports for unstable coefficients.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import msgspec
import numpy as np

from core.admittance import N_AXES, AdmittanceModel, StepOut, make_model
from core.params import ModelParams
from sim import profiles
from sim.operator import Goal, OperatorArm, OperatorParams
from sim.plant import LagDelayPlant, PlantParams

V_DIVERGED = 3.0
"""m/s: a measured speed beyond this (12x the hand-guiding limit) ends a run as diverged."""


class Trace(msgspec.Struct, kw_only=True):
    """Per-step signals of one run on one axis (SI). Closed-loop fields are empty in open loop."""

    model: str
    t: np.ndarray  # s
    f_raw: np.ndarray  # N: force on the sensor before the deadband
    f: np.ndarray  # N: force after the deadband (the model's input)
    intention: np.ndarray  # Intention code, section 2.1
    b: np.ndarray  # N s/m
    m: np.ndarray  # kg
    a: np.ndarray  # m/s^2: model acceleration
    v: np.ndarray  # m/s: model velocity
    x: np.ndarray  # m: model displacement since start
    x_meas: np.ndarray  # m: robot measured position (closed loop)
    v_meas: np.ndarray  # m/s: robot measured velocity (closed loop)
    goal: np.ndarray  # m: operator's goal position (closed loop)
    diverged: bool = False


def _arrays(n: int) -> dict[str, np.ndarray]:
    return {
        k: np.zeros(n)
        for k in ("t", "f_raw", "f", "intention", "b", "m", "a", "v", "x", "x_meas", "v_meas", "goal")
    }


def _keep(out: dict[str, np.ndarray], k: int, s: StepOut, axis: int) -> None:
    """Row ``k`` of the model's own figures on ``axis``: force, intention, damping, mass, a, v, x."""
    out["f"][k] = s.f[axis]
    out["intention"][k] = int(s.intention[axis])
    out["b"][k] = s.b[axis]
    out["m"][k] = s.m[axis]
    out["a"][k] = s.a[axis]
    out["v"][k] = s.v[axis]
    out["x"][k] = s.x[axis]


def open_loop(params: ModelParams, profile: profiles.Profile, model: AdmittanceModel | None = None) -> Trace:
    """Feed the scripted profile straight into the model, as the paper's Fig. 8 simulation does.

    ``model`` (optional, at rest) replaces ``make_model(params)``: for experiment-only laws.
    """
    model = model or make_model(params)
    t, f_raw = profiles.sample(profile, params.cycle_s)
    n = t.size
    out = _arrays(n)
    out["t"], out["f_raw"] = t, f_raw
    axis = profile.axis
    w = [0.0] * N_AXES
    for k in range(n):
        w[axis] = float(f_raw[k])
        _keep(out, k, model.step(w), axis)
    empty = np.zeros(0)
    return Trace(
        model=model.name or params.model,
        x_meas=empty,
        v_meas=empty,
        goal=empty,
        **{k: v for k, v in out.items() if k not in ("x_meas", "v_meas", "goal")},
    )


def closed_loop(
    params: ModelParams,
    goal: Goal,
    duration_s: float,
    operator: OperatorParams | None = None,
    plant: PlantParams | None = None,
    axis: int = 0,
    disturbance: Callable[[float], float] | None = None,
) -> Trace:
    """The model between the operator arm and the robot plant on one axis for ``duration_s`` s.

    ``goal`` is the operator's intended trajectory on that axis (a 1-axis Goal); ``disturbance``
    (optional) adds a force (N) to the sensor reading, e.g. a test tap or sensor noise.
    """
    ts = params.cycle_s
    plant_p = plant or PlantParams(ts=ts)
    if not math.isclose(plant_p.ts, ts):
        raise ValueError(f"plant ts {plant_p.ts} differs from the model's {ts}")
    model = make_model(params)
    arm = OperatorArm(goal, operator, ts=ts, axes=1)
    robot = LagDelayPlant(plant_p, axes=1)
    n = math.floor(duration_s / ts + 1e-9)
    out = _arrays(n)
    w = [0.0] * N_AXES
    diverged = False
    k = 0
    for k in range(n):
        t = (k + 1) * ts
        f_raw = float(arm.step(t, robot.measured)[0])
        if disturbance is not None:
            f_raw += disturbance(t)
        w[axis] = f_raw
        s = model.step(w)
        x_meas = robot.step([s.delta[axis]])
        v_meas = float(robot.velocity[0])
        out["t"][k] = t
        out["f_raw"][k] = f_raw
        _keep(out, k, s, axis)
        out["x_meas"][k] = x_meas[0]
        out["v_meas"][k] = v_meas
        out["goal"][k] = float(goal(t)[0][0])
        if not (abs(v_meas) <= V_DIVERGED):  # also catches NaN
            diverged = True
            break
    if diverged:
        out = {key: val[: k + 1] for key, val in out.items()}
    return Trace(model=params.model, diverged=diverged, **out)
