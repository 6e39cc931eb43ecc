"""Step-response metrics of a closed-loop trace (pure numpy).

Definitions (used for the paper's Table 4, Huynh, Verlinden, Vande Wouwer 2017)
------------------------------------------------------------------------------
All metrics take a step of the set point from ``r_initial`` to ``r_final`` at
time ``t0``; the step amplitude is ``A = r_final - r_initial``.

rise time
    Time from the first crossing of ``r_initial + 0.1 A`` to the first crossing
    of ``r_initial + 0.9 A`` by the output (10-90 % of the final set point).
    Crossing instants are linearly interpolated between samples.
settling time
    Time after which the output stays within ``band * |A|`` of ``r_final``
    until the end of the trace; the instant the output enters the band for the
    last time is linearly interpolated. It is measured from an origin:
    ``"t0"`` (the set-point step) or ``"rise"`` (the 10 % crossing, where the
    rise time starts). The paper's Table 4 settling times (PID 1.08 s, GPC
    0.38 s, LQMPC 0.41 s) are reproduced by the **5 % band measured from the
    10 % crossing** (1.02, 0.38, 0.41 s on the linear model); the 2 % band
    from t0 gives 2.05, 0.36, 0.39 s and the 5 % band from t0 1.06, 0.28,
    0.31 s (see docs/controllers.md). The paper's convention is the default
    of :func:`step_metrics` (``SETTLING_BAND_PAPER``, ``SETTLING_ORIGIN_PAPER``).
overshoot
    ``100 * max(0, max_t sign(A) (y - r_final)) / |A|`` [%] over the trace.
maximum input
    ``max |u|`` [V].
input energy
    ``integral u^2 dt`` [V^2 s]; the input is piecewise constant (zero-order
    hold), so the integral is the exact rectangle sum ``sum u_k^2 dt_k`` with
    ``dt_k = t_{k+1} - t_k`` (the last interval repeats the previous one).
final error
    ``r_final - y[-1]`` [rad].
"""
from __future__ import annotations

import math

import numpy as np

from .errors import ConfigError

__all__ = ["rise_time", "settling_time", "overshoot_pct", "max_abs_input", "input_energy",
           "final_error", "step_metrics", "common_lag", "wheel_ground_travel", "wheel_slip",
           "SETTLING_BAND_PAPER", "SETTLING_ORIGIN_PAPER"]

#: Settling band and origin that reproduce the settling times of the paper's Table 4.
SETTLING_BAND_PAPER = 0.05
SETTLING_ORIGIN_PAPER = "rise"


def _as_1d(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array (one wheel), got shape {a.shape}")
    return a


def _crossing(t: np.ndarray, s: np.ndarray, level: float) -> float:
    """First instant at which ``s`` reaches ``level`` from below (linear interpolation); nan if never."""
    idx = np.flatnonzero(s >= level)
    if idx.size == 0:
        return float("nan")
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    s0, s1 = s[i - 1], s[i]
    return float(t[i - 1] + (level - s0) / (s1 - s0) * (t[i] - t[i - 1]))


def rise_time(t, y, r_final: float, r_initial: float = 0.0, lo: float = 0.1, hi: float = 0.9) -> float:
    """10-90 % rise time [s] of ``y`` towards ``r_final`` (interpolated crossings).

    Parameters
    ----------
    t, y : array_like
        Time [s] and output samples, 1-D.
    r_final, r_initial : float
        Set point after and before the step.
    lo, hi : float
        Fractions of the step amplitude (defaults 10 % and 90 %).

    Returns
    -------
    float
        ``t(hi) - t(lo)``, or nan if ``y`` never reaches the ``hi`` level.
    """
    t, y = _as_1d("t", t), _as_1d("y", y)
    amp = r_final - r_initial
    if amp == 0:
        return float("nan")
    s = (y - r_initial) / amp  # normalised, rising from 0 to 1
    return _crossing(t, s, hi) - _crossing(t, s, lo)


def settling_time(t, y, r_final: float, t0: float = 0.0, r_initial: float = 0.0, band: float = 0.02,
                  origin: str = "t0") -> float:
    """Settling time [s] for a band of ``band * |step|`` around ``r_final``.

    Parameters
    ----------
    t, y : array_like
        Time [s] and output, 1-D.
    r_final, r_initial : float
        Set point after and before the step at ``t0``.
    band : float
        Band as a fraction of the step amplitude (0.02 = 2 %).
    origin : {"t0", "rise"}
        Measure from the step instant ``t0`` or from the 10 % crossing.

    Returns
    -------
    float
        The (interpolated) instant of the last entry into the band minus the
        origin; 0 if the output is never outside the band after ``t0``; nan if
        the last sample is still outside the band.
    """
    t, y = _as_1d("t", t), _as_1d("y", y)
    amp = abs(r_final - r_initial)
    if amp == 0:
        return float("nan")
    if origin == "t0":
        t_origin = t0
    elif origin == "rise":
        t_origin = _crossing(t, (y - r_initial) / (r_final - r_initial), 0.1)
    else:
        raise ValueError(f"origin: expected 't0' or 'rise', got {origin!r}")
    tol = band * amp
    err = np.abs(y - r_final)
    outside = np.flatnonzero((err > tol) & (t >= t0 - 1e-12))
    if outside.size == 0:
        return 0.0
    i = int(outside[-1])
    if i == len(t) - 1:
        return float("nan")
    e0, e1 = err[i], err[i + 1]
    t_in = t[i] + (e0 - tol) / (e0 - e1) * (t[i + 1] - t[i])
    return float(t_in - t_origin)


def overshoot_pct(y, r_final: float, r_initial: float = 0.0) -> float:
    """Overshoot beyond ``r_final`` in percent of the step amplitude (0 if none)."""
    y = _as_1d("y", y)
    amp = r_final - r_initial
    if amp == 0:
        return float("nan")
    return float(max(0.0, np.max(np.sign(amp) * (y - r_final))) / abs(amp) * 100.0)


def max_abs_input(u) -> float:
    """Largest input magnitude ``max |u|`` [V]."""
    return float(np.max(np.abs(_as_1d("u", u))))


def input_energy(t, u) -> float:
    """``integral u^2 dt`` [V^2 s] of a zero-order-hold input (exact rectangle sum)."""
    t, u = _as_1d("t", t), _as_1d("u", u)
    if len(t) < 2:
        return 0.0
    dt = np.diff(t)
    dt = np.append(dt, dt[-1])
    return float(np.sum(u * u * dt))


def final_error(y, r_final: float) -> float:
    """``r_final - y[-1]`` [rad]."""
    return float(r_final - _as_1d("y", y)[-1])


def step_metrics(t, r, y, u, t0: float, band: float = SETTLING_BAND_PAPER,
                 origin: str = SETTLING_ORIGIN_PAPER) -> dict:
    """All step-response metrics of one wheel.

    Parameters
    ----------
    t : array_like, shape (N,)
        Time [s].
    r, y, u : array_like, shape (N,)
        Set point [rad], output [rad] and input [V] samples.
    t0 : float
        Instant of the set-point step [s]; the settling time is measured from it.
    band, origin : float, str
        Settling convention (see :func:`settling_time`); the default, 5 %
        measured from the 10 % crossing, reproduces the paper's Table 4.

    Returns
    -------
    dict
        ``rise_time_s, settling_time_s, overshoot_pct, max_abs_input_v,
        input_energy_v2s, final_error_rad``.
    """
    t, r, y, u = (_as_1d(n, v) for n, v in (("t", t), ("r", r), ("y", y), ("u", u)))
    if not (len(t) == len(r) == len(y) == len(u)):
        raise ValueError(f"t, r, y, u: expected equal lengths, got {len(t)}, {len(r)}, {len(y)}, {len(u)}")
    r_initial, r_final = float(r[0]), float(r[-1])
    return {
        "rise_time_s": rise_time(t, y, r_final, r_initial),
        "settling_time_s": settling_time(t, y, r_final, t0, r_initial, band, origin),
        "overshoot_pct": overshoot_pct(y, r_final, r_initial),
        "max_abs_input_v": max_abs_input(u),
        "input_energy_v2s": input_energy(t, u),
        "final_error_rad": final_error(y, r_final),
    }


def common_lag(t, r, y) -> tuple[float, float]:
    """The time lag common to every wheel and what it leaves: ``(lag [s], residual RMS [rad])``.

    ``r`` and ``y`` (shape (N, 2) or (N,)) are set points and wheel angles. The tracking error is
    fitted, by least squares over all wheels and samples, as one pure lag tau of the set points,
    ``y - r ~ -tau dr/dt`` (first order in tau); the residual is the error that no lag explains.
    On a path this separates two kinds of error: wheels late by the same time keep the robot on
    its path, behind schedule, while the residual (e.g. the wheels erring differently, where they
    accelerate in opposite directions as the curvature changes) is where an error of the path can come
    from (its size alone does not rank path errors: how the wheels' errors differ over time counts). For
    ``y(t) = A sin(w (t - tau))`` against ``r = A sin(w t)`` over whole periods the fit is
    ``sin(w tau) / w`` and the residual RMS ``A (1 - cos(w tau)) / sqrt(2)``.
    nan, nan when the set points do not move.
    """
    t = _as_1d("t", t)
    r = np.asarray(r, dtype=float).reshape(len(t), -1)
    y = np.asarray(y, dtype=float).reshape(len(t), -1)
    if len(t) < 3 or r.shape != y.shape:
        raise ValueError(f"r, y: expected equal shapes of N >= 3 samples, got {r.shape} and {y.shape}")
    if not np.any(np.ptp(r, axis=0) > 0.0):
        return math.nan, math.nan
    w = np.gradient(r, t, axis=0)
    ww = float(np.sum(w * w))
    e = y - r
    tau = -float(np.sum(e * w)) / ww
    res = e + tau * w
    return tau, float(np.sqrt(np.mean(res * res)))


def _positive(name: str, v: float, unit: str) -> float:
    v = float(v)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{name}: expected a finite length > 0 {unit}, got {v!r}")
    return v


def wheel_ground_travel(pose, track_width: float) -> np.ndarray:
    """(N, 2) ground travel [m] of each drive wheel's centre (left, right) along the frame's heading.

    ``pose`` is the (N, 3) trace of the frame's x [m], y [m] and yaw [rad] on the floor; the frame's
    origin is the midpoint of the wheel axle (robot_mjcf/wmr.xml). Per sample interval, with the yaw
    increment wrapped to (-pi, pi] and the mean heading psi_m = psi_k + dpsi / 2 of the two samples,

    .. math::  \\Delta s = \\Delta x \\cos\\psi_m + \\Delta y \\sin\\psi_m, \\qquad
               \\Delta s_{l,r} = \\Delta s \\mp (b / 2) \\Delta\\psi

    (left minus: the left wheel sits at +b/2 along the frame's y axis), summed from 0 at the first
    sample. It is what a wheel rolling without slip turns through times its radius: sideways skid of
    the frame does not enter (it is normal to the heading), nor does its pitch (the origin is on the
    axle). For a steady turn the chord between two samples is parallel to the mean heading, so the
    sample-rate integration errs by (dpsi)^2 / 24 of the travel. The frame's roll, which tilts the
    axle, is neglected.

    Parameters
    ----------
    pose : array_like, shape (N, 3)
        Frame x [m], y [m], yaw [rad] (yaw may wrap at +-pi).
    track_width : float
        Distance b between the drive wheels' centres [m] (``RobotIndex.track_width``).
    """
    p = np.asarray(pose, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 1:
        raise ConfigError(f"pose: expected an (N, 3) array of x [m], y [m], yaw [rad], got shape {p.shape}")
    half = 0.5 * _positive("track_width", track_width, "m")
    dpsi = np.diff(p[:, 2])
    dpsi = np.arctan2(np.sin(dpsi), np.cos(dpsi))
    psi_m = p[:-1, 2] + 0.5 * dpsi
    ds = np.diff(p[:, 0]) * np.cos(psi_m) + np.diff(p[:, 1]) * np.sin(psi_m)
    out = np.zeros((len(p), 2))
    out[1:, 0] = np.cumsum(ds - half * dpsi)
    out[1:, 1] = np.cumsum(ds + half * dpsi)
    return out


def wheel_slip(theta, pose, wheel_radius: float, track_width: float) -> np.ndarray:
    """(N, 2) slip of each drive wheel [rad]: the angle it turned beyond its rolling.

    ``theta - theta[0] - travel / wheel_radius``, with ``travel`` the wheel centre's ground travel along
    the heading (:func:`wheel_ground_travel`) and ``theta`` the wheels' true hinge angles [rad] (the
    trace's ``theta``, not an encoder's estimate), so that it means the same whichever encoder the
    robot carries. Positive when a wheel spins ahead of its travel (traction-limited acceleration
    forward), negative when it lags (braking skid), 0 from the first sample. The nominal
    ``wheel_radius`` is used: a tyre's contact sinking into the floor rolls on a slightly smaller
    radius, which reads as a small positive slip proportional to the distance.

    Parameters
    ----------
    theta : array_like, shape (N, 2)
        True wheel angles, left and right [rad].
    pose : array_like, shape (N, 3)
        Frame x [m], y [m], yaw [rad] at the same samples.
    wheel_radius : float
        Drive-wheel (tyre) radius [m] (``RobotIndex.wheel_radius``).
    track_width : float
        Distance between the drive wheels' centres [m].
    """
    th = np.asarray(theta, dtype=float)
    p = np.asarray(pose, dtype=float)
    if th.ndim != 2 or th.shape[1] != 2 or len(th) != len(p):
        raise ConfigError(f"theta: expected an (N, 2) array of wheel angles [rad] with one row per pose sample "
                          f"(N = {len(p)}), got shape {th.shape}")
    r = _positive("wheel_radius", wheel_radius, "m")
    return th - th[:1] - wheel_ground_travel(p, track_width) / r
