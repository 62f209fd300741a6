"""Other readings of the reference model (Wu et al. 2021), to see which one fits the paper's claims.

The paper prints none of Wu et al.'s equations, only "the same m_d, b_d and a smoothing factor
eps = 0.99" (Table 1); core.admittance.reference_law is our main reading. The variants here differ
in one assumption each (docs/EXPERIMENTS.md, "Which reading of the reference model"):

- ``mass_fixed``: only the damping adapts, the virtual mass stays m_d (no m/b coupling);
- ``eps_fast``: eps weighs the target, b(k) = eps b_target + (1 - eps) b(k-1) (a near switch);
- ``eps_per_second``: eps = 0.99 per second, not per 4 ms cycle (time constant 100 s: near fixed).

They are experiment-only models: nothing outside hrc/experiments uses them.
"""

from __future__ import annotations

from core.admittance import AdmittanceModel, ReferenceModel
from core.params import AxisParams, paper_preset
from hrc.experiments import metrics
from hrc.experiments.loop import open_loop
from hrc.experiments.paper import model_metrics
from sim import profiles


class MassFixedReference(ReferenceModel):
    """Reference damping law, virtual mass held at m_d."""

    name = "reference/mass_fixed"

    def _law(self, j: int, intention: int, v_b: float, a_b: float, p: AxisParams) -> tuple[float, float]:
        b, _ = super()._law(j, intention, v_b, a_b, p)
        return b, p.m_d


class FastEpsReference(AdmittanceModel):
    """eps weighs the target: b(k) = eps b_target + (1 - eps) b(k-1); m/b fixed."""

    name = "reference/eps_fast"

    def _law(self, j: int, intention: int, v_b: float, a_b: float, p: AxisParams) -> tuple[float, float]:
        target = p.ref_b_low if v_b * a_b > 0.0 else p.ref_b_high
        b = p.eps * target + (1.0 - p.eps) * self._b[j]
        return b, b * p.m_d / p.b_d


class PerSecondEpsReference(AdmittanceModel):
    """eps = 0.99 per second: the per-cycle factor is eps ** ts."""

    name = "reference/eps_per_second"

    def _law(self, j: int, intention: int, v_b: float, a_b: float, p: AxisParams) -> tuple[float, float]:
        target = p.ref_b_low if v_b * a_b > 0.0 else p.ref_b_high
        e = p.eps ** self.params.cycle_s
        b = e * self._b[j] + (1.0 - e) * target
        return b, b * p.m_d / p.b_d


VARIANTS: dict[str, type[AdmittanceModel]] = {
    "reference": ReferenceModel,
    "mass_fixed": MassFixedReference,
    "eps_fast": FastEpsReference,
    "eps_per_second": PerSecondEpsReference,
}


def compare(peak: float = 40.0, pause: float = 6.0, discretisation: str = "euler") -> dict:
    """The proposed model's stop-time saving against each reading, and each reading's figures."""
    prof = profiles.fig8(peak=peak, reverse=peak, pause=pause)
    ph = profiles.phases(prof)
    base = paper_preset("reference", discretisation)
    ax = base.axes[prof.axis]
    v_ref = max(peak - ax.deadband, 0.0) / ax.b_d
    proposed = model_metrics(open_loop(paper_preset("proposed", discretisation), prof), ph, v_ref)
    out: dict = {"peak_n": peak, "pause_s": pause, "proposed_stop_time_s": proposed["stop_time_s"]}
    out["readings"] = {}
    for name, cls in VARIANTS.items():
        m = model_metrics(open_loop(base, prof, cls(base)), ph, v_ref)
        out["readings"][name] = {
            "stop_time_s": m["stop_time_s"],
            "constant_end_speed_mps": m["constant_end_speed_mps"],
            "accel_mean_speed_mps": m["accel_mean_speed_mps"],
            "proposed_stop_saving": metrics.relative_change(proposed["stop_time_s"], m["stop_time_s"]),
        }
    return out
