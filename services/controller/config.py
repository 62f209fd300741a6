"""Configuration of the admittance controller: its model (what a person sets) and its own settings.

The payload, the sensor mount and the cycle are the cell's (cell.yaml, common/cell.py). The YAML's
``model:`` holds what a person sets (core.params.ModelSettings); the full parameters of the six
axes are derived from it at load (rotational axes from the translational law, the period from the
cell's cycle) and logged at start; ``python -m common.configdoc show controller FILE`` prints them.
Each field's description is in its type (the README table is generated from it).
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar

import msgspec

from common.cell import CellConfig, CellSpec
from common.config import ConfigError, SensorMount
from core.params import ModelParams, ModelSettings, cell_preset
from core.payload import PayloadParams


def _d(text: str, **bounds: object) -> msgspec.Meta:
    return msgspec.Meta(description=text, **bounds)  # type: ignore[arg-type]


class ControllerConfig(CellConfig, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Everything the controller needs; the model parameters change only at start.

    The cell spec must hold ``payload``: an unknown 40 kg load would read as a 390 N push.
    ``model`` is the derived ModelParams; in the YAML it is written as core.params.ModelSettings.
    """

    MOVED: ClassVar[dict[str, str]] = {
        "payload": "payload", "mount": "mount", "model.ts": "cycle.cycle_s",
    }
    FILE_FORMS: ClassVar[dict[str, type]] = {"model": ModelSettings}
    """Fields whose YAML form is another type (documented as that type)."""

    model: Annotated[ModelParams, _d(
        "The admittance model: what a person sets (core.params.ModelSettings); the six axes' full "
        "parameters are derived from it (rotational axes at grip_radius, period from the cell's cycle)"
    )] = msgspec.field(default_factory=lambda: cell_preset("proposed"))
    wrench_timeout: Annotated[float, _d("A wrench older than this means no force, s.", gt=0, le=1.0)] = 0.020
    overload_force: Annotated[float, _d(
        "External force (after payload compensation) on any sample since the last cycle above which "
        "the cycle counts as no force (an impact is not a push; the supervisor latches on its own "
        "limit), N.", gt=0)] = 250.0
    overload_torque: Annotated[float, _d("The same for the external torque, N m.", gt=0)] = 80.0
    frozen_after_s: Annotated[float, _d(
        "Valid samples whose values stay within frozen_tolerance (or whose ft_sequence does not advance) "
        "this long mean frozen sensor data: no force until it moves again, s.", gt=0, le=1.0)] = 0.05
    frozen_tolerance: Annotated[float, _d(
        "How far (N, N m) values may move and still count as not changing; 0: exactly the same.",
        ge=0)] = 0.0
    axes_enabled: Annotated[tuple[bool, bool, bool, bool, bool, bool], _d(
        "Axes x y z rx ry rz the model may move (a disabled axis gets no force).")] = (True,) * 6
    realtime: Annotated[bool, _d(
        "SCHED_FIFO for Zenoh's threads, which run the cycle (carries on without).")] = True
    rt_priority: Annotated[int, _d("SCHED_FIFO priority (below robot_gw's 40).", ge=2, le=99)] = 36

    def __post_init__(self) -> None:
        if self.cell.payload is None:
            raise ValueError("the cell spec has no payload: identify it (hrc experiment calibrate); "
                             "an unknown 40 kg load would read as a 390 N push")
        if abs(self.model.ts - self.cell.cycle.cycle_s) > 1e-12:
            raise ValueError(f"model.ts {self.model.ts} s is not the cell's cycle "
                             f"{self.cell.cycle.cycle_s} s")

    @classmethod
    def from_file(cls, data: dict[str, Any], spec: CellSpec) -> dict[str, Any]:
        """The YAML's ``model:`` (ModelSettings) derived into ModelParams at the cell's cycle."""
        raw = data.get("model", {})
        if isinstance(raw, dict) and "axes" in raw:
            raise ConfigError("$.model.axes: the six axes are derived now: write the x y z law as "
                              "model.translation and the lever arm of rx ry rz as model.grip_radius "
                              "(services/controller/README.md)")
        try:
            settings = msgspec.convert(raw, ModelSettings, strict=True)
        except msgspec.ValidationError as exc:
            text = str(exc)
            where = text.replace("`$", "`$.model") if "`$" in text else f"{text} - at `$.model`"
            raise ConfigError(where) from None
        data["model"] = msgspec.to_builtins(settings.params(spec.cycle.cycle_s))
        return data

    def derived(self) -> dict[str, Any]:
        """What the code derived rather than read (logged at start): the period, the rotational axes."""
        rot = self.model.axes[3:]
        same = rot[0] == rot[1] == rot[2]
        axes = msgspec.to_builtins(rot[0]) if same else [msgspec.to_builtins(a) for a in rot]
        return {"ts": self.model.ts, "rotational_axes": axes}

    # -- from the cell spec (cell.yaml): the names the controller's code uses ------------------
    @property
    def payload(self) -> PayloadParams:
        """The load on the sensor (cell spec: payload)."""
        return self.cell.payload  # type: ignore[return-value]

    @property
    def mount(self) -> SensorMount:
        """The sensor mount (cell spec: mount)."""
        return self.cell.mount
