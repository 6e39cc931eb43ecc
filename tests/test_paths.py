"""Reference paths and their wheel set points (wmr_sim.paths), against geometry derived by hand.

References for the hand derivations: differential drive, rim speeds v -+ omega b / 2
(e.g. Siegwart, Nourbakhsh, Scaramuzza, "Introduction to Autonomous Mobile Robots",
2nd ed., section 3.2); lemniscate of Bernoulli r^2 = a^2 cos 2 phi, curvature 3 rho / a^2;
lemniscate of Gerono x = a sin t, y = a sin t cos t (Lawrence, "A Catalog of Special Plane
Curves", 1972).
"""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.integrate import quad

from wmr_sim import paths
from wmr_sim.errors import ConfigError
from wmr_sim.model import load_model


@pytest.fixture(scope="module")
def rb():
    """Wheel radius and track width of the robot model (not typed here)."""
    _, ix = load_model()
    return ix.wheel_radius, ix.track_width


# ----------------------------------------------------------------------------- circle
@pytest.mark.parametrize("turns", [1.0, -1.0])
def test_circle_wheel_speed_ratio_and_travel(rb, turns):
    r, b = rb
    R = 0.5
    sp = paths.path_setpoints(paths.circle(R, turns), r, b)
    d = np.diff(sp.wheels, axis=0)
    moving = np.abs(d).max(axis=1) > 1e-9
    inner, outer = (0, 1) if turns > 0 else (1, 0)     # turning left: the left wheel is inside
    ratio = d[moving, outer] / d[moving, inner]
    # By hand: both rims turn about the same centre, at radii R + b/2 and R - b/2.
    assert ratio == pytest.approx(np.full(ratio.shape, (R + b / 2) / (R - b / 2)), rel=1e-6)
    assert sp.wheels[-1, outer] == pytest.approx(2 * math.pi * (R + b / 2) / r, rel=1e-9)
    assert sp.wheels[-1, inner] == pytest.approx(2 * math.pi * (R - b / 2) / r, rel=1e-9)
    # The planned pose goes round once and comes back to the start, heading +-2 pi.
    assert np.hypot(*sp.pose[-1, :2]) < 1e-9
    assert sp.pose[-1, 2] == pytest.approx(2 * math.pi * turns, abs=1e-9)
    # Every planned point is at distance R from the centre (0, +-R), within the sagitta of the
    # interpolation between 1 mm grid vertices, ds^2 / (8 R) = 2.5e-7 m.
    centre = np.array([0.0, math.copysign(R, turns)])
    sag = (paths.DS ** 2) / (8 * R)
    assert np.hypot(*(sp.pose[:, :2] - centre).T) == pytest.approx(np.full(len(sp.t), R), abs=1.01 * sag)


def test_circle_profile_duration_and_limits_by_hand(rb):
    r, b = rb
    R, v_max, a_max = 0.5, 0.3, 0.6
    sp = paths.path_setpoints(paths.circle(R), r, b, v_max=v_max, a_max=a_max, a_lat=10.0)
    g = 1 + b / (2 * R)                 # outer rim speed / centre speed
    vc, ac = v_max / g, a_max / g       # centre speed and acceleration limits
    L = 2 * math.pi * R
    # Trapezoidal profile: accelerate and brake at ac, cruise at vc: T = L / vc + vc / ac.
    assert sp.t_end - sp.t_start == pytest.approx(L / vc + vc / ac, abs=0.011)
    assert sp.max_rim_speed == pytest.approx(v_max, rel=1e-4)
    assert np.max(sp.v) == pytest.approx(vc, rel=1e-4)
    # The outer rim's acceleration is the limit (second differences of the sampled wheel angles).
    assert sp.max_rim_accel == pytest.approx(a_max, rel=0.02)
    # Rest before and after: the set points do not move in the lead-in and the hold.
    n0 = int(round(sp.t_start / sp.ts))
    assert np.all(sp.wheels[:n0 + 1] == 0.0)
    k_end = int(round(sp.t_end / sp.ts))
    assert np.all(sp.wheels[k_end:] == sp.wheels[-1])
    assert np.allclose(np.diff(sp.t), 0.01)


def test_lateral_acceleration_limits_the_speed(rb):
    r, b = rb
    R, a_lat = 0.5, 0.05
    sp = paths.path_setpoints(paths.circle(R), r, b, a_lat=a_lat)
    # v^2 / R <= a_lat  ->  v <= sqrt(a_lat R), below the rim-speed limit here.
    assert math.sqrt(a_lat * R) < 0.3 / (1 + b / (2 * R))
    assert np.max(sp.v) == pytest.approx(math.sqrt(a_lat * R), rel=1e-4)
    assert np.max(sp.v ** 2 / R) <= a_lat * (1 + 1e-4)


# ----------------------------------------------------------------------------- rounded square
def test_rounded_square_length_closure_and_shape():
    side, rc = 1.0, 0.2
    p = paths.rounded_square(side, rc, transition=0.0)
    # By hand: four straights of side - 2 rc and four quarter circles of radius rc.
    assert p.length == pytest.approx(4 * (side - 2 * rc) + 2 * math.pi * rc, rel=1e-12)
    assert p.closed and np.hypot(p.x[-1] - p.x[0], p.y[-1] - p.y[0]) < 1e-9
    assert p.heading[-1] - p.heading[0] == pytest.approx(2 * math.pi, abs=1e-9)
    # Starts at the middle of the bottom edge heading +x, counter-clockwise: the square spans
    # x in [-side/2, side/2], y in [0, side].
    assert (p.x[0], p.y[0], p.heading[0]) == (0.0, 0.0, 0.0)
    assert p.x.min() == pytest.approx(-side / 2, abs=1e-6) and p.x.max() == pytest.approx(side / 2, abs=1e-6)
    assert p.y.min() == pytest.approx(0.0, abs=1e-6) and p.y.max() == pytest.approx(side, abs=1e-6)
    # Every point lies on an edge or on a corner arc of radius rc about its corner centre.
    h = side / 2
    centres = np.array([[h - rc, rc], [h - rc, side - rc], [-h + rc, side - rc], [-h + rc, rc]])
    on_edge = (np.isclose(p.y, 0, atol=1e-6) | np.isclose(p.y, side, atol=1e-6)) & (np.abs(p.x) <= h - rc + 1e-6) \
        | (np.isclose(np.abs(p.x), h, atol=1e-6) & (p.y >= rc - 1e-6) & (p.y <= side - rc + 1e-6))
    dist = np.min(np.hypot(p.x[:, None] - centres[None, :, 0], p.y[:, None] - centres[None, :, 1]), axis=1)
    on_arc = np.isclose(dist, rc, atol=1e-6)
    assert np.all(on_edge | on_arc)
    assert on_arc.sum() == pytest.approx(2 * math.pi * rc / p.length * len(p.s), rel=0.01)


def test_rounded_square_transitions_keep_length_closure_and_peak_curvature(rb):
    r, b = rb
    p = paths.rounded_square(1.0, 0.2, transition=0.1)
    assert p.length == pytest.approx(4 * 0.6 + 2 * math.pi * 0.2, rel=1e-12)
    assert np.hypot(p.x[-1] - p.x[0], p.y[-1] - p.y[0]) < 1e-9
    assert p.heading[-1] - p.heading[0] == pytest.approx(2 * math.pi, abs=1e-9)
    assert np.max(p.curvature) == pytest.approx(1 / 0.2, rel=1e-9)
    # Without transitions the yaw rate steps at the corner within one grid cell: the profile slows down for it
    # (the curvature-change term), but the step still gives the rim ~ v k b / (2 ts) in one sample
    # (1.7 m/s^2 measured); the clothoid ramps keep it within the 0.6 m/s^2 bound.
    sharp = paths.path_setpoints(paths.rounded_square(1.0, 0.2, transition=0.0), r, b)
    soft = paths.path_setpoints(p, r, b)
    assert soft.max_rim_accel <= 0.6 * 1.01 < sharp.max_rim_accel


# ----------------------------------------------------------------------------- figure-eight
@pytest.mark.parametrize("kind", ["bernoulli", "gerono"])
def test_figure_eight_heading_continuity_and_closure(kind):
    p = paths.figure_eight(1.0, kind)
    ds = p.s[1] - p.s[0]
    dpsi = np.diff(p.heading)
    # Continuous heading: each grid step turns by no more than the curvature allows.
    kmax = np.max(np.abs(p.curvature))
    assert np.max(np.abs(dpsi)) <= kmax * ds * 1.01
    # Lobes driven in opposite directions: the heading comes back to its start value.
    assert p.heading[-1] - p.heading[0] == pytest.approx(0.0, abs=1e-6)
    assert np.hypot(p.x[-1] - p.x[0], p.y[-1] - p.y[0]) < 1e-9
    # Starts at the crossing at the robot's rest pose, and crosses it again halfway.
    assert (p.x[0], p.y[0], p.heading[0]) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    half = np.hypot(*p.at([p.length / 2])[0, :2])
    assert half < 2e-6
    # The tips are a = width / 2 from the crossing.
    rho = np.hypot(p.x, p.y)
    assert rho.max() == pytest.approx(0.5, abs=1e-6)
    # Curvature at the tips: 3 / a for Bernoulli (3 rho / a^2 at rho = a), 1 / a for Gerono.
    tip = np.argmax(rho)
    assert abs(p.curvature[tip]) == pytest.approx(6.0 if kind == "bernoulli" else 2.0, rel=1e-3)


def test_figure_eight_length_against_quadrature():
    a = 0.5
    p = paths.figure_eight(2 * a, "gerono")
    # Independent arc length: integral of |(a cos t, a cos 2t)| dt over a period.
    L, _ = quad(lambda t: math.hypot(a * math.cos(t), a * math.cos(2 * t)), 0, 2 * math.pi, limit=200)
    assert p.length == pytest.approx(L, rel=1e-7)
    # Bernoulli: the length of the lemniscate of half-width a is 2 varpi a, varpi = 2 K(1/sqrt 2) / sqrt 2
    # = 2.62206 the lemniscate constant (K the complete elliptic integral; scipy's ellipk takes m = k^2).
    from scipy.special import ellipk
    pb = paths.figure_eight(2 * a, "bernoulli")
    assert pb.length == pytest.approx(4 * a * ellipk(0.5) / math.sqrt(2), rel=1e-7)


def test_forward_kinematics_of_the_wheel_set_points_retrace_the_path(rb):
    """Integrating the unicycle from the two wheel set points gives back the planned pose."""
    r, b = rb
    for p in (paths.figure_eight(), paths.rounded_square()):
        sp = paths.path_setpoints(p, r, b)
        d = np.diff(sp.wheels, axis=0) * r           # rim travel per sample [m]
        ds, dpsi = d.mean(axis=1), (d[:, 1] - d[:, 0]) / b
        x = y = psi = 0.0
        err = 0.0
        for k in range(len(ds)):
            # exact arc per sample
            ch = ds[k] * np.sinc(dpsi[k] / (2 * math.pi))
            x += ch * math.cos(psi + dpsi[k] / 2)
            y += ch * math.sin(psi + dpsi[k] / 2)
            psi += dpsi[k]
            err = max(err, math.hypot(x - sp.pose[k + 1, 0], y - sp.pose[k + 1, 1]))
        assert err < 5e-5, p.name
        assert psi == pytest.approx(sp.pose[-1, 2], abs=1e-6)


def test_placed_moves_the_start_pose():
    p = paths.rounded_square().placed((1.0, 2.0, math.pi / 2))
    assert (p.x[0], p.y[0], p.heading[0]) == pytest.approx((1.0, 2.0, math.pi / 2))
    # Rotated by 90 degrees: the first edge now runs along +y.
    assert p.x[100] == pytest.approx(1.0, abs=1e-12) and p.y[100] > 2.0


def test_plant_path_setpoints_reads_r_and_b_from_the_plant_index():
    p = paths.figure_eight()
    fake = SimpleNamespace(index=SimpleNamespace(wheel_radius=0.04, track_width=0.3))
    a = paths.plant_path_setpoints(fake, p)
    b = paths.path_setpoints(p, 0.04, 0.3)
    assert np.array_equal(a.wheels, b.wheels)
    assert (a.wheel_radius, a.track_width) == (0.04, 0.3)


# ----------------------------------------------------------------------------- cross-track error
def test_cross_track_error_of_a_known_offset():
    p = paths.rounded_square(1.0, 0.2, transition=0.1)
    # Points between the grid vertices, moved by delta along the left normal.
    s = (np.arange(50, len(p.s) - 50, 37) + 0.5) * (p.s[1] - p.s[0])
    g = p.at(s)
    for delta in (0.02, -0.03):
        xy = g[:, :2] + delta * np.column_stack([-np.sin(g[:, 2]), np.cos(g[:, 2])])
        e = paths.cross_track_error(p, xy)
        # delta < corner radius 0.2 m: the nearest point is the foot of the normal.
        assert e == pytest.approx(np.full(len(s), delta), abs=3e-5)
        assert paths.cross_track_error(p, xy, signed=False) == pytest.approx(np.full(len(s), abs(delta)), abs=3e-5)


def test_cross_track_error_circle_and_polyline_by_hand():
    R = 0.5
    c = paths.circle(R)
    # Centre at (0, R); a point at radius R + 0.1 is outside, i.e. right of a counter-clockwise path.
    ang = np.linspace(0.3, 5.9, 7)
    pts = np.column_stack([(R + 0.1) * np.sin(ang), R - (R + 0.1) * np.cos(ang)])
    assert paths.cross_track_error(c, pts) == pytest.approx(np.full(7, -0.1), abs=1e-5)
    # Plain polyline: the segment (0,0)-(1,0); beyond its end the distance is to the end vertex.
    line = np.array([[0.0, 0.0], [1.0, 0.0]])
    e = paths.cross_track_error(line, [[0.5, -0.1], [0.2, 0.3], [1.3, 0.4]])
    assert e == pytest.approx([-0.1, 0.3, 0.5])


def test_argument_checks_name_the_argument():
    with pytest.raises(ConfigError, match="corner_radius"):
        paths.rounded_square(1.0, 0.6)
    with pytest.raises(ConfigError, match="kind"):
        paths.figure_eight(kind="lissajous")
    with pytest.raises(ConfigError, match="v_max"):
        paths.path_setpoints(paths.circle(), 0.05, 0.22, v_max=0.0)
    with pytest.raises(ConfigError, match="xy"):
        paths.cross_track_error(paths.circle(), np.zeros(3))


def test_cross_track_error_follows_the_driven_branch_at_the_crossing():
    p = paths.figure_eight(1.0, "bernoulli")
    # A point 5 mm along the first branch from the crossing and 10 mm to its left. The branches of
    # the lemniscate of Bernoulli cross at right angles, both straight there (curvature 3 rho / a^2 = 0),
    # so the other branch is only 5 mm away.
    g = p.at([0.005])[0]
    n = np.array([-math.sin(g[2]), math.cos(g[2])])
    pt = (g[:2] + 0.01 * n)[None]
    assert abs(paths.cross_track_error(p, pt)[0]) == pytest.approx(0.005, abs=2e-4)
    # Told where the robot should be (arc length 5 mm), the error is to the branch being driven.
    assert paths.cross_track_error(p, pt, s_hint=[0.005])[0] == pytest.approx(0.01, abs=1e-5)
    # ... and half a path later, on the second pass through the crossing, to the other branch.
    assert abs(paths.cross_track_error(p, pt, s_hint=[p.length / 2])[0]) == pytest.approx(0.005, abs=2e-4)
    with pytest.raises(ConfigError, match="s_hint"):
        paths.cross_track_error(p, pt, s_hint=[0.0, 1.0])


def test_cross_track_window_wraps_round_a_closed_path():
    R = 0.5
    c = paths.circle(R)
    # 5 cm past the end of the lap (i.e. into the next one), 1 cm outside the circle (right of the path),
    # while the robot should be at the end: the error is the 1 cm, not the distance to the end point.
    a = 0.05 / R
    pt = np.array([[(R + 0.01) * math.sin(a), R - (R + 0.01) * math.cos(a)]])
    assert paths.cross_track_error(c, pt, s_hint=[c.length])[0] == pytest.approx(-0.01, abs=1e-5)
    # An open path does not wrap: the nearest point in the window is the end vertex.
    half = paths.PlanarPath("arc", c.s, c.x, c.y, c.heading, c.curvature, closed=False)
    e = paths.cross_track_error(half, pt, s_hint=[c.length], signed=False)[0]
    assert e == pytest.approx(math.hypot(pt[0, 0], pt[0, 1]), abs=1e-6)
