"""The controller's rule for one robot cycle: wrench in, MotionCommand fields out. No I/O.

newest Wrench (sensor frame) -> payload compensation and rotation to the base frame
(core.payload) -> deadband and admittance model (core.admittance) -> one step per RobotState.
A missing, stale or invalid wrench counts as no force: the model then stops on its own law. So do
frozen sensor data and an overload on any record since the last cycle (every record a Wrench
message carries goes through :meth:`ControllerCore.observe_wrench`, core.sensorcheck).

The model follows the robot (ModelParams.follow_robot, the cell preset): every RobotState says
which step robot_gw commanded for the previous IPOC and the walls' eq. 12 factor of the approval
it came from. Where that step is slower than the model's own step for that IPOC or goes the other
way, a cap, a brake, a hold or a wall changed the motion: the model's velocity is set to it, so
that walls, caps and stops do not wind the model up. One exception keeps eq. 12 as the paper
means it: while the operator pushes along the motion, the walls' attenuation is divided out (the
walls scale the model's step, they do not slow the model), so that pushing harder goes deeper
instead of meeting a hard wall; once the push stops or turns, the model takes the robot's real
speed, so a pull moves the robot off the wall at once.
"""

from __future__ import annotations

import math
from collections import deque

import msgspec

from common.messages import ParamChange, RobotState, Vec6, Wrench, out_of_range
from core.admittance import AdmittanceModel, StepOut, make_model
from core.frames import abc9, mul9
from core.params import ModelParams
from core.payload import PayloadParams, external_wrench, wrench_of_payload
from core.sensorcheck import ForceLimits, Liveness, first_over_limit
from core.units import NS_PER_S
from core.vectors import all_finite
from services.controller import params

NO_FORCE: Vec6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
KEPT_STEPS = 16  # own steps remembered by IPOC, to compare with what robot_gw reports it executed
FOLLOW_ABS = 1e-7  # m (rad) per cycle: a smaller difference from the model's own step is rounding
FOLLOW_REL = 0.02  # or this share of the model's own step
GAIN_ZERO = 1e-3  # a wall gain below this: the wall stopped the axis (beyond the outer wall)


class CoreParams(msgspec.Struct, frozen=True, kw_only=True):
    """What the controller's rule reads, built once at start from its config and the cell spec
    (services.controller.shell.core_params); no defaults of its own, so no second source of a limit."""

    model: ModelParams  # the law; its period is the cell's cycle
    payload: PayloadParams  # the cell spec's load, compensated before the law
    mount_abc: tuple[float, float, float]  # the sensor frame in the tool frame (cell spec), rad
    axes_enabled: tuple[bool, ...]  # x y z rx ry rz the model may move
    wrench_timeout_s: float  # an older wrench is no force
    overload_force: float  # N, external, on any record since the last cycle: no force
    overload_torque: float  # N m, the same for torque
    frozen_after_s: float  # unchanging valid samples this long: frozen data, no force
    frozen_tolerance: float  # N, N m: how far values may move and still count as unchanged


class ControllerCore:
    """One admittance model plus the frame and payload handling in front of it."""

    def __init__(self, cfg: CoreParams) -> None:
        self.params = cfg
        self.payload: PayloadParams = cfg.payload
        self.model: AdmittanceModel = make_model(cfg.model)
        self._mount = abc9(*cfg.mount_abc)
        self._mask = tuple(1.0 if on else 0.0 for on in cfg.axes_enabled)
        self.no_force_cycles = 0
        self.followed = 0  # axis-cycles where the model was set to what the robot executed
        self._deadband = tuple(a.deadband for a in cfg.model.axes)
        self._steps: deque[tuple[int, tuple[float, ...]]] = deque(maxlen=KEPT_STEPS)
        self.liveness = Liveness(cfg.frozen_after_s, cfg.frozen_tolerance)
        self.limits = ForceLimits(force=cfg.overload_force, torque=cfg.overload_torque)
        self.overload = ""  # why a record since the last cycle was an overload ('' : none)
        self.overload_cycles = 0
        self.frozen_cycles = 0
        self.settings = params.settings_of(cfg.model)  # the live law parameters
        self._blend_from = cfg.model
        self._blend_to: ModelParams | None = None  # blending toward these (a live change)
        self._blend_k = 0
        self._blend_cycles = max(1, round(params.BLEND_S / cfg.model.cycle_s))

    def set_param(self, name: str, value: float | str, stamp_ns: int, by: str = "") -> ParamChange:
        """A live change of one law parameter (services/controller/params.py), validated like the
        YAML (ParamError otherwise); the model blends to it over params.BLEND_S, its state kept."""
        old = params.names(self.settings)[name] if name in params.names(self.settings) else math.nan
        settings = params.with_value(self.settings, name, value)
        self.settings = settings
        self._blend_from = self.model.params  # where it is now (mid-blend too)
        self._blend_to = settings.params(self.params.model.cycle_s)
        self._blend_k = 0
        return params.change(name, old, params.names(settings)[name], stamp_ns, by)

    def _blend_step(self) -> None:
        if self._blend_to is None:
            return
        self._blend_k += 1
        k = self._blend_k / self._blend_cycles
        self.model.retune(params.blend(self._blend_from, self._blend_to, k))
        if k >= 1.0:
            self._blend_to = None

    def observe_wrench(self, wrench: Wrench, pose: Vec6 | None) -> None:
        """Every record a message carries, as it arrives: the liveness watch, and the overload check
        at the newest robot pose (remembered until the next cycle)."""
        samples = wrench.samples()
        for s in samples:
            self.liveness.observe(s)
            if not self.overload and out_of_range(s.status):  # saturated: at least the sensor's range
                self.overload = f"a reading beyond the sensor's range (status {s.status:#010x})"
        if pose is None or self.overload:
            return
        r = mul9(abc9(pose[3], pose[4], pose[5]), self._mount)
        load_f, load_t = wrench_of_payload(r, self.payload)
        self.overload = first_over_limit(samples, load_f, load_t, self.limits)

    def follow(self, state: RobotState, wrench: Vec6 = NO_FORCE) -> int:
        """Set the model's velocity to what robot_gw executed where that differs (see the module doc).

        Returns the number of axes changed. Only ever slows the model down or turns it with the robot,
        never speeds it up: a ramp that lets the robot run on while the walls attenuate must not push
        the model. Off (0) for the paper's open scheme.
        """
        if not self.params.model.follow_robot or state.last_step_ipoc == 0:
            return 0
        # the model's own step that the executed one came from: the approval's IPOC (a horizon step
        # executed a cycle or two later is the same step, not a change to follow); a brake: that cycle's
        source = state.last_step_source or state.last_step_ipoc
        mine = next((d for ipoc, d in self._steps if ipoc == source), None)
        ts = self.params.model.cycle_s
        v = self.model.state.v
        n = 0
        for j in range(6):
            executed = state.last_step[j]
            g = state.last_wall_gain[j]
            if not (math.isfinite(executed) and math.isfinite(g)):
                continue
            push = wrench[j]
            pushing = push * v[j] > 0.0 and abs(push) > self._deadband[j]
            if pushing:  # eq. 12 scales the model's step: its attenuation is not followed
                model_step = executed / g if g >= GAIN_ZERO else 0.0
            else:
                model_step = executed
            own = mine[j] if mine is not None else v[j] * ts
            if abs(model_step - own) <= max(FOLLOW_ABS, FOLLOW_REL * abs(own)):
                continue
            v_new = model_step / ts
            if abs(v_new) < abs(v[j]) or v_new * v[j] < 0.0:
                self.model.follow(j, v_new)
                n += 1
        self.followed += n
        return n

    def human_wrench(self, state: RobotState, wrench: Wrench | None, wrench_age_ns: int) -> Vec6 | None:
        """The operator's wrench in the base frame, or None when there is no usable sample."""
        if wrench is None or not wrench.valid or wrench_age_ns > self.params.wrench_timeout_s * NS_PER_S:
            return None
        if self.overload:  # an impact since the last cycle: not a push to follow
            self.overload = ""
            self.overload_cycles += 1
            return None
        if self.liveness.frozen:  # the link lives, the data does not
            self.frozen_cycles += 1
            return None
        r_base_sensor = mul9(abc9(state.pose[3], state.pose[4], state.pose[5]), self._mount)
        f, t = external_wrench(wrench.force, wrench.torque, r_base_sensor, self.payload)
        out = (float(f[0]), float(f[1]), float(f[2]), float(t[0]), float(t[1]), float(t[2]))
        if not all_finite(out):
            return None
        return out

    def step(self, state: RobotState, wrench: Wrench | None, wrench_age_ns: int) -> tuple[StepOut, bool]:
        """Advance the model one cycle; returns its output and whether a real force was used."""
        w = self.human_wrench(state, wrench, wrench_age_ns)
        used = w is not None
        if w is None:
            self.no_force_cycles += 1
            w = NO_FORCE
        else:
            w = tuple(v * k for v, k in zip(w, self._mask, strict=True))  # type: ignore[assignment]  # six in, six out (strict zip)
        self.follow(state, w)
        self._blend_step()
        out = self.model.step(w)
        self._steps.append((state.ipoc, out.delta))
        return out, used

    def reset(self) -> None:
        """Back to rest (quiescence, zero velocity)."""
        self.model.reset()


def as_vec6(values: tuple[float, ...]) -> Vec6:
    """Six plain floats from a 6-sequence, for a message field (refuses any other length)."""
    a, b, c, d, e, f = values
    return (float(a), float(b), float(c), float(d), float(e), float(f))
