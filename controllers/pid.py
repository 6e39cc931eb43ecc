"""Discrete parallel PID with filtered derivative and anti-windup tracking (Eqs. 6-7).

References
----------
Huynh, Verlinden, Vande Wouwer (2017), "Comparative Application of Model
Predictive Control Strategies to a Wheeled Mobile Robot", J. Intell. Robot.
Syst., section 4, Eqs. (6)-(7), Table 3, Fig. 8.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .base import Controller, saturate
from .errors import check_bool, check_real
from .models import TS_PAPER, DiscreteModel, black_box_tf, paper_model

if TYPE_CHECKING:            # annotations only: python-control is imported where a law is designed
    import control as ct

__all__ = ["PID", "PID_DEFAULTS", "pid_tf", "pid_loop", "pid_phase_margin", "nichols_chart"]

#: Table 3 of the paper and the 12 V supply.
PID_DEFAULTS = {"kp": 10.7910, "tau_i": 1.2416, "tau_d": 0.0932, "n": 8.1766, "umax": 12.0, "constrained": True}


class PID(Controller):
    r"""Discrete parallel PID of the paper (Eqs. 6-7).

    With the error :math:`\epsilon_k = r_k - y_k`,

    .. math::
        u_k &= p_k + i_k + d_k, \qquad p_k = K_p \epsilon_k \qquad\text{(Eq. 6)}\\
        d_k &= \frac{\tau_d}{\tau_d + N T_s} d_{k-1}
              + \frac{K_p N \tau_d}{\tau_d + N T_s} (\epsilon_k - \epsilon_{k-1})\\
        i_k &= i_{k-1} + \Big(\frac{K_p}{\tau_i}\epsilon_k
              - \frac{1}{T_i}\Delta u_{sat}\Big) T_s,
              \qquad T_i = \sqrt{\tau_i \tau_d} \qquad\text{(Eq. 7)}

    and the applied input is :math:`\mathrm{sat}(u_k)` with
    :math:`|u| \le u_{max}`.

    Anti-windup: the paper calls :math:`\Delta u_{sat}` "the absolute value of
    the difference between the unconstrained input and the saturation"; an
    absolute value would wind the integrator the wrong way at the negative
    bound, so the signed back-calculation
    :math:`\Delta u_{sat} = v_{k-1} - \mathrm{sat}(v_{k-1})` of the previous
    sample's unsaturated input :math:`v` is used (causal, Astrom-Hagglund
    tracking). ``constrained=False`` switches the tracking off (plain
    saturation, for comparison).

    Parameters
    ----------
    model : DiscreteModel, optional
        Only its sample time is used (default: the paper's, Ts = 0.01 s).
    kp : float
        Proportional gain K_p [V/rad] (> 0).
    tau_i, tau_d : float
        Integral and derivative time constants [s] (> 0).
    n : float
        Derivative filter ratio N (> 0); the filter pole is tau_d / N.
    umax : float
        Input bound [V] (> 0).
    constrained : bool
        Anti-windup tracking on (default, as in the paper) or off.
    """

    #: Table 3's tuning and the 12 V supply, the one home of the PID's defaults.
    DEFAULTS = PID_DEFAULTS
    PARAM_KINDS = {"kp": "real", "tau_i": "real", "tau_d": "real", "n": "real", "umax": "real",
                   "constrained": "bool"}

    def __init__(self, model: DiscreteModel | None = None, kp: float = PID_DEFAULTS["kp"],
                 tau_i: float = PID_DEFAULTS["tau_i"], tau_d: float = PID_DEFAULTS["tau_d"],
                 n: float = PID_DEFAULTS["n"], umax: float = PID_DEFAULTS["umax"],
                 constrained: bool = PID_DEFAULTS["constrained"]):
        self._use_model(model)
        self.kp = check_real("kp", kp, lo=0.0, lo_open=True, unit="V/rad")
        self.tau_i = check_real("tau_i", tau_i, lo=0.0, lo_open=True, unit="s")
        self.tau_d = check_real("tau_d", tau_d, lo=0.0, lo_open=True, unit="s")
        self.n = check_real("n", n, lo=0.0, lo_open=True)
        self.umax = check_real("umax", umax, lo=0.0, lo_open=True, unit="V")
        self.constrained = check_bool("constrained", constrained)
        self.preview = 1
        self.fallbacks = 0
        ts = self.ts
        # Precomputed coefficients of Eqs. (6)-(7).
        self._ki = self.kp / self.tau_i * ts                               # integral gain per sample
        self._ad = self.tau_d / (self.tau_d + self.n * ts)                 # derivative filter pole
        self._bd = self.kp * self.n * self.tau_d / (self.tau_d + self.n * ts)
        self.t_track = math.sqrt(self.tau_i * self.tau_d)                 # Eq. (7): T_i
        self._kt = ts / self.t_track if self.constrained else 0.0
        self.reset()

    @property
    def params(self) -> dict:
        return {"kp": self.kp, "tau_i": self.tau_i, "tau_d": self.tau_d, "n": self.n,
                "umax": self.umax, "constrained": self.constrained, "t_track": self.t_track, "ts": self.ts}

    def reset(self, y0: float = 0.0, u0: float = 0.0) -> None:
        """Rest at ``y0`` with the integral term holding ``u0`` (zero error, no derivative)."""
        self._i = float(u0)
        self._d = 0.0
        self._e_prev = 0.0
        self._excess = 0.0  # v_{k-1} - sat(v_{k-1})
        self.fallbacks = 0

    def step(self, y: float, r_preview) -> float:
        e = float(r_preview[0]) - float(y)
        p = self.kp * e                                                     # Eq. (6): p_k
        self._i += self._ki * e - self._kt * self._excess                  # Eq. (7): i_k
        self._d = self._ad * self._d + self._bd * (e - self._e_prev)       # Eq. (6): d_k
        self._e_prev = e
        v = p + self._i + self._d
        u = saturate(v, self.umax, y, r_preview)
        self._excess = v - u
        return u


def pid_tf(kp: float = PID_DEFAULTS["kp"], tau_i: float = PID_DEFAULTS["tau_i"],
           tau_d: float = PID_DEFAULTS["tau_d"], n: float = PID_DEFAULTS["n"],
           ts: float | None = TS_PAPER) -> ct.TransferFunction:
    r"""Linear (unsaturated) transfer function C of the PID of Eq. (6).

    Discrete (``ts`` given): :math:`C(z) = K_p + \frac{K_p T_s}{\tau_i}\frac{1}{1-z^{-1}}
    + \frac{K_p N \tau_d}{\tau_d + N T_s}\frac{1-z^{-1}}{1-\frac{\tau_d}{\tau_d+NT_s}z^{-1}}`.
    Continuous (``ts=None``): :math:`C(s) = K_p (1 + \frac{1}{\tau_i s} + \frac{\tau_d s}{1 + \tau_d s / N})`,
    the analogue form the discrete law approximates.
    """
    import control as ct   # lazily: python-control takes ~1 s to import
    if ts is None:
        s = ct.tf([1.0, 0.0], [1.0])
        return kp * (1 + 1 / (tau_i * s) + tau_d * s / (1 + tau_d / n * s))
    ad = tau_d / (tau_d + n * ts)
    bd = kp * n * tau_d / (tau_d + n * ts)
    z = ct.tf([1.0, 0.0], [1.0], ts)
    return kp + kp * ts / tau_i * z / (z - 1) + bd * (z - 1) / (z - ad)


def pid_loop(model: DiscreteModel | None = None, **tuning) -> ct.TransferFunction:
    """Discrete open loop L(z) = C(z) G(z) with G the ZOH-discretised Eq. (5) at Ts = 0.01 s."""
    model = model if model is not None else paper_model()
    t = {**{k: PID_DEFAULTS[k] for k in ("kp", "tau_i", "tau_d", "n")}, **tuning}
    return pid_tf(t["kp"], t["tau_i"], t["tau_d"], t["n"], model.ts) * model.tf


def pid_phase_margin(model: DiscreteModel | None = None, continuous: bool = False, **tuning) -> dict:
    """Phase margin [deg] and crossover [rad/s] of the PID loop.

    Parameters
    ----------
    continuous : bool
        False (default): discrete loop C(z) G(z) at the model's Ts (what runs).
        True: the analogue loop C(s) G(s) of Eq. (5), the design the paper's
        80 degrees refers to.

    Returns
    -------
    dict
        ``pm_deg, wc_rad_s, gm_db`` (``gm_db`` is inf if the phase never crosses -180 deg).
    """
    import control as ct   # lazily: python-control takes ~1 s to import
    t = {**{k: PID_DEFAULTS[k] for k in ("kp", "tau_i", "tau_d", "n")}, **tuning}
    if continuous:
        L = pid_tf(t["kp"], t["tau_i"], t["tau_d"], t["n"], None) * black_box_tf()
    else:
        L = pid_loop(model, **t)
    gm, pm, wcg, wcp = ct.margin(L)
    gm_db = 20 * np.log10(gm) if np.isfinite(gm) else float("inf")
    return {"pm_deg": float(pm), "wc_rad_s": float(wcp), "gm_db": float(gm_db)}


def nichols_chart(path, model: DiscreteModel | None = None, **tuning):
    """Draw the Black-Nichols chart of the PID loop (the paper's Fig. 8) to a PNG at ``path``.

    Both the discrete loop C(z) G(z) and the analogue design C(s) G(s) are
    drawn, with their phase margins in the legend. Uses the matplotlib Agg
    backend; returns ``path``.
    """
    import control as ct   # lazily: python-control takes ~1 s to import
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = {**{k: PID_DEFAULTS[k] for k in ("kp", "tau_i", "tau_d", "n")}, **tuning}
    Ld = pid_loop(model, **t)
    Lc = pid_tf(t["kp"], t["tau_i"], t["tau_d"], t["n"], None) * black_box_tf()
    pmd = pid_phase_margin(model, **t)["pm_deg"]
    pmc = pid_phase_margin(model, continuous=True, **t)["pm_deg"]
    nyq = np.pi / Ld.dt
    w = np.logspace(-1, np.log10(0.999 * nyq), 800)
    fig, ax = plt.subplots(figsize=(7, 5.5))
    ct.nichols_grid(ax=ax)
    for L, lab in ((Lc, f"C(s)G(s), PM = {pmc:.1f} deg"), (Ld, f"C(z)G(z), Ts = {Ld.dt:g} s, PM = {pmd:.1f} deg")):
        resp = ct.frequency_response(L, w)
        mag = np.squeeze(resp.magnitude)
        ph = np.unwrap(np.squeeze(resp.phase)) * 180 / np.pi
        ax.plot(ph, 20 * np.log10(mag), label=lab)
    ax.set_xlim(-270, -60)
    ax.set_ylim(-40, 60)
    ax.set_xlabel("open-loop phase [deg]")
    ax.set_ylabel("open-loop gain [dB]")
    ax.set_title("PID loop in the Black-Nichols chart (paper Fig. 8)")
    ax.legend(loc="lower right")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
