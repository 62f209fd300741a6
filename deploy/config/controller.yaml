# controller: the payload, sensor mount and cycle are the cell's (cell.yaml beside this file).
# model: what a person sets. The rotational axes rx ry rz are DERIVED from `translation` at
# `grip_radius` (core.params.rotational; logged at start; `python -m common.configdoc show controller
# deploy/config/controller.yaml` prints all six axes), the period from the cell's cycle.
cell: cell.yaml
model:
  model: proposed  # fixed | reference | proposed | guarded (core.params.MODEL_NAMES; docs/CONTROL.md)
  discretisation: zoh
  translation:  # x y z (SI): Table 1 of the paper with a 10 N deadband
    m_d: 150.0
    b_d: 120.0
    b_min: 50.0
    b_max: 180.0
    l1: 40.0
    l2: 10.0
    alpha: 0.7
    phi: 0.2
    m_0: 100.0
    beta: 8.0
    gamma_scale: 1000.0
    abs_a_max: 1.75
    eps: 0.99
    ref_b_low: 50.0
    ref_b_high: 180.0
    v_zero: 0.0001
    a_zero: 0.0001
    f_zero: 0.0
    deadband: 10.0
    m_max: 450.0
    m_min: 30.0
    osc_swing: 0.004
    a_guard: 0.25
  grip_radius: 0.5  # m: rx ry rz take the translational law at this lever arm (5 N m deadband)
  tank:
    enabled: true
    initial: 0.5
    max: 2.0
  guard:  # the guarded model's oscillation watch and response (docs/CONTROL.md)
    evidence_tau: 1.0
    evidence_on: 1.2
    rise_tau: 0.1
    s_max: 4.0
    hold: 2.0
    relax_tau: 2.0
    mass_rise_tau: 1.0
    mass_fall_tau: 0.5
    mass_exponent: 0.75
