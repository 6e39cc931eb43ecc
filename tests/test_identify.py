"""Identification on the MuJoCo robot (Figs. 5-6) against the paper's Eq. (5)."""
from __future__ import annotations

import pytest

from wmr_sim.identify import identify

K_PAPER, TAU_PAPER = 1.715, 0.09    # Eq. (5)


def test_identified_gain_within_5_percent(identification):
    assert abs(identification.K / K_PAPER - 1) < 0.05


def test_identified_time_constant_within_10_percent(identification):
    assert abs(identification.tau / TAU_PAPER - 1) < 0.10


def test_every_step_was_fitted_on_both_wheels(identification):
    steps = identification.per_step
    assert len(steps) == 24
    assert {s["wheel"] for s in steps} == {"left", "right"}
    for s in steps:
        assert 1.5 < s["K"] < 2.0 and 0.06 < s["tau"] < 0.12


def test_wheel_slip_during_identification_below_1_percent(identification):
    assert identification.slip_pct < 1.0


@pytest.mark.slow
def test_halving_the_timestep_changes_K_and_tau_by_less_than_1_percent(identification):
    half = identify(timestep=identification.timestep / 2)
    assert abs(half.K / identification.K - 1) < 0.01
    assert abs(half.tau / identification.tau - 1) < 0.01


def test_identified_time_constant_matches_the_hand_model_of_the_compiled_robot(identification):
    """Not circular: tau predicted from the compiled MJCF and the motor constants alone, against the fit.

    The 0.09 s of Eq. (5) holds by construction (the armature was derived from it, robot_mjcf/README.md,
    "Armature"); this test checks instead that the simulated robot behaves like its own hand model.
    Straight driving, per wheel: J dw/dt = Km i - B w with i = (U - Kb w) / R (Eqs. 1-3, L = 0), so
        tau = J / (Km Kb / R + B),
        J = wheel-joint inertia (wheel spin inertia + armature, the joint's entry of the mass matrix)
          + (M / 2) r^2 (half the robot's mass M, reflected to the wheel through its radius r).
    From the model: J = 1.98e-3 + (3.3246 / 2) 0.05^2 = 6.136e-3 kg m^2, tau = 0.08990 s; the fit gives
    0.08959 s (-0.34 %). Tolerance 2 %: the hand model leaves out the caster ball and the odometer wheels
    (their rolling inertias reflected to the wheels add ~0.1 %), the odometer springs and the tyre contact
    (compliance and micro-slip let the wheel run ahead of the body), and the 50 Hz fit scatters by about
    +-1 % from step to step. A wrong inertia shows: 5 % more frame mass alone moves tau by 2.3 %.
    """
    import mujoco
    import numpy as np

    from wmr_sim.params import DEFAULT
    from wmr_sim.plants import MujocoPlant

    plant = MujocoPlant(settle=0.0)
    m = plant.model
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    mot = DEFAULT.motor
    damping = mot.Km * mot.Kb / mot.R + mot.B                  # N m s/rad
    for dof in plant.index.wheel_dof:
        j_wheel = float(M[dof, dof])                           # spin inertia about the hinge + armature
        assert j_wheel == pytest.approx(float(m.dof_armature[dof]) + 2.1e-4, rel=1e-9)   # Table 1 wheel
        J = j_wheel + 0.5 * float(m.body_mass.sum()) * plant.index.wheel_radius ** 2
        tau_hand = J / damping
        assert tau_hand == pytest.approx(0.0899, abs=2e-4)
        assert abs(identification.tau / tau_hand - 1) < 0.02, (identification.tau, tau_hand)
