"""CI step-response checks: the 1 rad step of each controller on the MuJoCo robot (issue 4 bands).

Select alone with ``pytest -m step_response``. References: the paper's Table 4
(typed here) and the linear plant's response (paper: "almost identical").
"""
from __future__ import annotations

import pytest

pytestmark = pytest.mark.step_response

# Paper, Table 4: rise [s], max input [V], input benefit [%].
PAPER = {"pid": (0.51, 12.0, None), "gpc": (0.33, 3.1, 74.0), "lqmpc": (0.34, 2.44, 80.0)}
CONTROLLERS = list(PAPER)


@pytest.fixture(scope="module")
def table():
    from experiments.table4 import table4
    return table4("mujoco")


@pytest.mark.parametrize("name", CONTROLLERS)
def test_rise_time_within_008_s_of_the_paper(table, name):
    assert abs(table["rows"][name]["rise_time_s"] - PAPER[name][0]) <= 0.08


@pytest.mark.parametrize("name", CONTROLLERS)
def test_overshoot_at_most_2_percent(table, name):
    assert table["rows"][name]["overshoot_pct"] <= 2.0


@pytest.mark.parametrize("name", CONTROLLERS)
def test_max_input_within_20_percent(table, name):
    assert abs(table["rows"][name]["max_abs_input_v"] / PAPER[name][1] - 1) <= 0.20


@pytest.mark.parametrize("name", ["gpc", "lqmpc"])
def test_input_benefit_within_8_points(table, name):
    assert abs(table["rows"][name]["input_benefit_pct"] - PAPER[name][2]) <= 8.0


@pytest.mark.parametrize("name", CONTROLLERS)
def test_mujoco_and_linear_outputs_almost_identical(table, name):
    assert table["rows"][name]["rms_vs_linear_rad"] <= 0.03


@pytest.mark.parametrize("name", [
    pytest.param("pid", marks=pytest.mark.xfail(
        strict=True, reason="the paper's PID (tau_i = 1.24 s) is still 5.0 counts short at t = 4 s on the "
                            "linear model too: its integral tail after the anti-windup phase, not the robot")),
    "gpc", "lqmpc"])
def test_final_error_at_most_2_counts(table, name):
    assert table["rows"][name]["final_error_counts"] <= 2.0


def test_both_wheels_agree_on_a_straight_step(table):
    for name in CONTROLLERS:
        row = table["rows"][name]
        assert row["right_wheel"]["rise_time_s"] == pytest.approx(row["rise_time_s"], abs=0.01)


def test_mpc_uses_less_electrical_energy_than_pid(table):
    rows = table["rows"]
    for name in ("gpc", "lqmpc"):
        assert rows[name]["electrical_energy_j"] < rows["pid"]["electrical_energy_j"]
