"""Wheel-angle set points sampled at the control period.

Each generator returns an array of shape (N,) of set points r_k [rad] at
t_k = k * ts, k = 0..N-1, N = round(duration / ts) + 1 (both ends included).

References
----------
Huynh, Verlinden, Vande Wouwer (2017): 1 rad steps (Table 4, Figs. 9, 15, 19,
22), a 30 rad step (Fig. 16), ramps (Figs. 17, 20).
"""
from __future__ import annotations

import math

import numpy as np

from .errors import ConfigError

__all__ = ["time_grid", "step", "ramp"]


def _check(name: str, value, *, positive: bool = False, nonneg: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{name}: expected a finite number, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(f"{name}: expected a value > 0, got {value!r}")
    if nonneg and value < 0:
        raise ConfigError(f"{name}: expected a value >= 0, got {value!r}")
    return float(value)


def time_grid(duration: float, ts: float = 0.01) -> np.ndarray:
    """Sample times [s] 0, ts, ..., duration."""
    duration = _check("duration", duration, positive=True)
    ts = _check("ts", ts, positive=True)
    return np.arange(int(round(duration / ts)) + 1) * ts


def step(amplitude: float = 1.0, t0: float = 1.0, duration: float = 4.0, ts: float = 0.01) -> np.ndarray:
    """Step of ``amplitude`` [rad] at ``t0`` [s]: r_k = amplitude for t_k >= t0, else 0."""
    a = _check("amplitude", amplitude)
    t0 = _check("t0", t0, nonneg=True)
    t = time_grid(duration, ts)
    if t0 > t[-1]:
        raise ConfigError(f"t0: expected a set-point change within the run [0, {t[-1]:g}] s, got {t0:g}")
    return np.where(t >= t0 - 1e-9, a, 0.0)


def ramp(slope: float = 1.0, t0: float = 1.0, duration: float = 4.0, ts: float = 0.01,
         amplitude: float | None = None) -> np.ndarray:
    """Ramp of ``slope`` [rad/s] starting at ``t0`` [s], held once it reaches ``amplitude`` [rad] (if given)."""
    s = _check("slope", slope)
    t0 = _check("t0", t0, nonneg=True)
    t = time_grid(duration, ts)
    r = s * np.clip(t - t0, 0.0, None)
    if amplitude is not None:
        a = _check("amplitude", amplitude)
        r = np.clip(r, -abs(a), abs(a))
    return r
