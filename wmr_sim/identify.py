"""Identification of the black-box model (paper section 3.2, Figs. 5-6) on the MuJoCo robot.

Successive 1 V steps from 0 to 12 V are applied to both motors with the
signed 0.66 V friction compensation, the odometers are sampled at 50 Hz,
and a first-order model K / (tau s + 1) from voltage to wheel speed is fitted
to every step with :func:`scipy.optimize.curve_fit`. The fit is made on the
measured wheel angle (the integral of the first-order speed response), which
is what the odometers deliver; the speed shown in Fig. 6 is its numerical
derivative. The averages of K and tau over the steps and both wheels are the
identified model G(s) = K / (s (tau s + 1)) of Eq. (5).

References
----------
Huynh, Verlinden, Vande Wouwer (2017), section 3.2, Eqs. (4)-(5), Figs. 5-6.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import curve_fit

from controllers.models import K_PAPER, TAU_PAPER

from .errors import ConfigError
from .loop import Trace, run_closed_loop
from .plants import MujocoPlant
from .setpoints import check_number

__all__ = ["VoltageController", "IdentResult", "identify", "staircase"]

SAMPLE_PERIOD = 0.02   # s, 50 Hz (paper, Fig. 5)
#: Duration of each voltage level [s]: at least 5 samples at 50 Hz (0.1 s), at most 5 minutes.
HOLD_RANGE_S = (0.1, 300.0)


class VoltageController:
    """Open-loop 'controller' that outputs its reference as a voltage [V] (for identification)."""

    preview = 1
    fallbacks = 0

    def __init__(self, ts: float):
        self.ts = ts

    def reset(self, y0: float = 0.0, u0: float = 0.0) -> None:
        pass

    def step(self, y: float, r_preview) -> float:
        return float(r_preview[0])


def staircase(u_max: float = 12.0, du: float = 1.0, hold: float = 1.0, ts: float = SAMPLE_PERIOD) -> np.ndarray:
    """Voltage schedule [V] at period ``ts``: 0 V for ``hold``, then steps of ``du`` up to ``u_max``."""
    levels = np.arange(0.0, u_max + 1e-9, du)
    n = int(round(hold / ts))
    return np.repeat(levels, n)


def _angle_response(t, theta0, w0, K, tau, du):
    # Integral of the first-order speed step w(t) = w0 + K du (1 - exp(-t / tau)); Eq. (4).
    return theta0 + w0 * t + K * du * (t - tau * (1.0 - np.exp(-t / tau)))


@dataclass
class IdentResult:
    """Identified model and per-step fits."""

    K: float
    tau: float
    per_step: list[dict]
    slip_pct: float
    timestep: float
    trace: Trace

    def as_dict(self) -> dict:
        return {
            "K": self.K, "tau": self.tau, "K_paper": K_PAPER, "tau_paper": TAU_PAPER,
            "K_error_pct": 100.0 * (self.K / K_PAPER - 1.0),
            "tau_error_pct": 100.0 * (self.tau / TAU_PAPER - 1.0),
            "slip_pct": self.slip_pct, "timestep_s": self.timestep,
            "sample_period_s": SAMPLE_PERIOD, "per_step": self.per_step,
        }


def identify(plant: MujocoPlant | None = None, *, hold: float = 1.0, du: float = 1.0,
             u_max: float = 12.0, timestep: float | None = None) -> IdentResult:
    """Run the step-identification experiment on ``plant`` (default: a fresh MuJoCo robot).

    Parameters
    ----------
    hold : float
        Duration of each voltage level [s].
    du : float
        Step height [V].
    timestep : float, optional
        Physics timestep [s] of the default plant.

    Returns
    -------
    IdentResult
        ``K`` [rad/s/V] and ``tau`` [s] averaged over all steps of both wheels,
        ``per_step`` fits, and the wheel slip over the whole run [%]:
        100 * (true wheel angle - odometer estimate) / true wheel angle at the end.
    """
    hold = check_number("hold", hold)
    if not HOLD_RANGE_S[0] <= hold <= HOLD_RANGE_S[1]:
        raise ConfigError(f"hold: expected a level duration in [{HOLD_RANGE_S[0]:g}, {HOLD_RANGE_S[1]:g}] s "
                          f"(at least 5 samples at 50 Hz to fit K and tau; 5 minutes at most), "
                          f"got {hold:g}")
    du = check_number("du", du, positive=True)
    u_max = check_number("u_max", u_max, positive=True)
    if u_max / du > 1000:
        raise ConfigError(f"du: expected at most 1000 levels (u_max / du), got {u_max:g} / {du:g}")
    if plant is None:
        plant = MujocoPlant(timestep=timestep)
    ts = SAMPLE_PERIOD
    volts = staircase(u_max, du, hold, ts)
    ctrl = [VoltageController(ts), VoltageController(ts)]
    tr = run_closed_loop(plant, ctrl, volts, control_period=ts)
    n = int(round(hold / ts))
    per_step = []
    t_local = np.arange(n + 1) * ts
    # Voltage above the friction compensation actually applied (the top level 12 V + 0.66 V
    # is limited to 12 V, so the last step is 0.34 V high, not 1 V).
    ff = tr.meta["friction_ff"]
    u_eff = np.where(tr.voltage != 0.0, tr.voltage - ff * np.sign(tr.voltage), 0.0)
    for j, side in enumerate(("left", "right")):
        for s in range(1, len(volts) // n):
            k0 = s * n   # first sample with the new level applied
            seg = tr.y[k0:k0 + n + 1, j] if k0 + n < len(tr.t) else tr.y[k0:, j]
            tt = t_local[:len(seg)]
            du_s = float(u_eff[k0, j] - u_eff[k0 - 1, j])
            w0_guess = (tr.y[k0, j] - tr.y[k0 - 2, j]) / (2 * ts)
            f = lambda t, th0, w0, K, tau: _angle_response(t, th0, w0, K, tau, du_s)  # noqa: E731
            p, _ = curve_fit(f, tt, seg, p0=[seg[0], w0_guess, K_PAPER, TAU_PAPER],
                             bounds=([-np.inf, -np.inf, 0.0, 1e-3], [np.inf, np.inf, 10.0, 2.0]))
            per_step.append({"wheel": side, "u_from_v": float(volts[k0 - 1]), "u_to_v": float(volts[k0]), "du_effective_v": du_s,
                             "K": float(p[2]), "tau": float(p[3]), "w0_rad_s": float(p[1])})
    K = float(np.mean([s["K"] for s in per_step]))
    tau = float(np.mean([s["tau"] for s in per_step]))
    theta_end = tr.theta[-1]
    slip = float(np.max(np.abs(100.0 * (theta_end - tr.y[-1]) / theta_end)))
    return IdentResult(K=K, tau=tau, per_step=per_step, slip_pct=slip, timestep=plant.timestep, trace=tr)
