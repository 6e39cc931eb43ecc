"""Step metrics against hand-derived values (first- and second-order responses)."""
import math

import numpy as np
import pytest

from wmr_sim.metrics import (SETTLING_BAND_PAPER, SETTLING_ORIGIN_PAPER, final_error, input_energy,
                             max_abs_input, overshoot_pct, rise_time, settling_time, step_metrics)

TAU, T0 = 0.2, 1.0


def first_order(dt=1e-4, T=5.0, amp=1.0):
    t = np.arange(0.0, T, dt)
    y = np.where(t >= T0, amp * (1 - np.exp(-(t - T0) / TAU)), 0.0)
    r = np.where(t >= T0, amp, 0.0)
    return t, r, y


def test_rise_time_first_order_is_tau_ln9():
    t, _, y = first_order()
    # 10-90 %: tau ln(0.9/0.1) = 2.197 tau
    assert rise_time(t, y, 1.0) == pytest.approx(TAU * math.log(9), abs=1e-6)


@pytest.mark.parametrize("band", [0.02, 0.05])
def test_settling_first_order(band):
    t, _, y = first_order()
    # |y - 1| = exp(-(t - t0)/tau) = band  ->  t - t0 = tau ln(1/band): 3.912 tau (2 %), 2.996 tau (5 %)
    assert settling_time(t, y, 1.0, T0, band=band) == pytest.approx(TAU * math.log(1 / band), abs=1e-6)
    # from the 10 % crossing, tau ln(1/0.9) after t0
    assert settling_time(t, y, 1.0, T0, band=band, origin="rise") == pytest.approx(
        TAU * (math.log(1 / band) - math.log(1 / 0.9)), abs=1e-6)


def test_negative_step_and_amplitude():
    t, r, y = first_order(amp=-3.0)
    assert rise_time(t, y, -3.0) == pytest.approx(TAU * math.log(9), abs=1e-6)
    assert overshoot_pct(y, -3.0) == 0.0
    assert settling_time(t, y, -3.0, T0, band=0.02) == pytest.approx(TAU * math.log(50), abs=1e-6)


def test_overshoot_second_order():
    zeta, wn = 0.3, 10.0
    t = np.arange(0, 5, 1e-4)
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    # textbook: Mp = exp(-pi zeta / sqrt(1 - zeta^2)) = 37.23 %
    assert overshoot_pct(y, 1.0) == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)), abs=1e-3)


def test_energy_max_final():
    t = np.arange(300) * 0.01
    u = np.full(300, -2.0)
    assert input_energy(t, u) == pytest.approx(4.0 * 3.0)      # 2^2 V^2 over 3 s
    u2 = np.where(t < 1.0, 3.0, 0.0)
    assert input_energy(t, u2) == pytest.approx(9.0 * 1.0)
    assert max_abs_input([1.0, -5.5, 2.0]) == 5.5
    assert final_error([0.0, 0.9, 0.97], 1.0) == pytest.approx(0.03)


def test_not_settled_is_nan_and_shape_checks():
    t = np.arange(100) * 0.01
    y = t.copy()                                  # ramp that never settles at 2
    assert math.isnan(settling_time(t, y, 2.0, 0.0))
    assert math.isnan(rise_time(t, y, 2.0))
    with pytest.raises(ValueError, match="1-D"):
        max_abs_input(np.zeros((3, 2)))


def test_step_metrics_keys_and_paper_convention():
    t, r, y = first_order()
    u = np.exp(-t)
    m = step_metrics(t, r, y, u, T0)
    assert set(m) == {"rise_time_s", "settling_time_s", "overshoot_pct", "max_abs_input_v",
                      "input_energy_v2s", "final_error_rad"}
    assert SETTLING_BAND_PAPER == 0.05 and SETTLING_ORIGIN_PAPER == "rise"
    assert m["settling_time_s"] == pytest.approx(TAU * (math.log(20) - math.log(1 / 0.9)), abs=1e-6)
    assert m["max_abs_input_v"] == pytest.approx(1.0)
    assert m["overshoot_pct"] == 0.0


def test_common_lag_of_a_delayed_sinusoid_is_the_hand_formula():
    """y = A sin(w (t - tau)) against r = A sin(w t), whole periods: by hand the least-squares lag is
    sin(w tau) / w and the residual RMS A (1 - cos(w tau)) / sqrt(2) (metrics.common_lag's docstring)."""
    from wmr_sim.metrics import common_lag
    A, w, tau = 2.0, 2 * math.pi * 0.5, 0.04
    t = np.linspace(0.0, 8.0, 800001)                  # four periods, fine enough that dr/dt is exact to 1e-9
    r = np.column_stack([A * np.sin(w * t), -A * np.sin(w * t)])       # the wheels turning oppositely
    y = np.column_stack([A * np.sin(w * (t - tau)), -A * np.sin(w * (t - tau))])
    lag, res = common_lag(t, r, y)
    assert lag == pytest.approx(math.sin(w * tau) / w, rel=1e-6)
    assert res == pytest.approx(A * (1 - math.cos(w * tau)) / math.sqrt(2), rel=1e-5)
    # An error of the wheels against each other that no lag explains stays in the residual whole.
    d = 0.01 * np.sin(7 * w * t)
    lag2, res2 = common_lag(t, r, y + np.column_stack([d, -d]))
    assert lag2 == pytest.approx(lag, abs=1e-6)
    assert res2 == pytest.approx(math.hypot(res, 0.01 / math.sqrt(2)), rel=1e-5)
    assert all(math.isnan(v) for v in common_lag(t, np.ones_like(r), y))   # set points that do not move
