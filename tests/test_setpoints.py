"""Trapezoidal profiles and manoeuvres turned into wheel set points (basic motion formulae, by hand)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from wmr_sim.errors import ConfigError
from wmr_sim.model import load_model
from wmr_sim.setpoints import Arc, Straight, Turn, manoeuvre, trapezoid, trapezoid_profile


def test_trapezoid_respects_limits_and_reaches_the_distance():
    x = trapezoid_profile(2.0, v_max=1.0, a_max=2.0, ts=0.001)
    v = np.diff(x) / 0.001
    a = np.diff(v) / 0.001
    assert x[0] == 0 and x[-1] == 2.0
    assert v.max() <= 1.0 + 1e-9 and a.max() <= 2.0 + 1e-6
    # Total time by hand: t_acc = v/a = 0.5 s twice, cruise (2 - 0.5) / 1 = 1.5 s -> 2.5 s.
    assert len(x) - 1 == pytest.approx(2500, abs=1)


def test_triangular_profile_when_too_short():
    x = trapezoid_profile(0.1, v_max=1.0, a_max=2.0, ts=0.001)
    v = np.diff(x) / 0.001
    assert v.max() == pytest.approx(math.sqrt(2.0 * 0.1), rel=1e-2)   # peak sqrt(a L)


def test_trapezoid_set_point_starts_at_t0_and_holds():
    r = trapezoid(3.0, 2.0, 5.0, t0=1.0, duration=4.0)
    assert np.all(r[:100] == 0) and r[-1] == 3.0 and np.all(np.diff(r) >= 0)


def test_cornering_gives_the_two_wheels_different_set_points():
    _, ix = load_model()
    r, b = ix.wheel_radius, ix.track_width          # from the model, not typed twice
    m = manoeuvre([Straight(1.0), Turn(math.pi / 2), Straight(0.5)], r, b)
    dl, dr = m.wheels[-1]
    # By hand: straight parts 1.5 m on both wheels; turning left by pi/2 in place moves the
    # left rim back and the right rim forward by (pi/2) b/2.
    assert dl == pytest.approx((1.5 - math.pi / 2 * b / 2) / r)
    assert dr == pytest.approx((1.5 + math.pi / 2 * b / 2) / r)
    assert m.pose[-1] == pytest.approx([1.0, 0.5, math.pi / 2])
    # Rim speed of each wheel within v_max = 0.3 m/s.
    assert np.max(np.abs(np.diff(m.wheels, axis=0))) / 0.01 * r <= 0.3 + 1e-9


def test_arc_wheel_ratio_and_final_pose():
    r, b = 0.05, 0.22
    m = manoeuvre([Arc(0.5, math.pi / 2)], r, b)
    dl, dr = m.wheels[-1]
    assert dr / dl == pytest.approx((0.5 + b / 2) / (0.5 - b / 2))
    assert m.pose[-1] == pytest.approx([0.5, 0.5, math.pi / 2], abs=1e-12)   # quarter circle to the left


def test_bad_manoeuvres_are_refused():
    with pytest.raises(ConfigError, match="segment"):
        manoeuvre(["left"], 0.05, 0.22)
    with pytest.raises(ConfigError, match="radius"):
        manoeuvre([Arc(-1.0, 1.0)], 0.05, 0.22)
    with pytest.raises(ConfigError, match="at least one"):
        manoeuvre([], 0.05, 0.22)
