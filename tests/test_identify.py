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
