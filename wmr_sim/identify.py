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
    #: Beyond the paper (not in :meth:`as_dict`, whose numbers the report keeps): 95 % bootstrap
    #: intervals of K and tau over the steps, each step's standard errors from the fit covariance, and
    #: the discrete ARX fit of the CARIMA model from the odometer data (:func:`arx_fit`).
    uncertainty: dict | None = None

    def full_dict(self) -> dict:
        """:meth:`as_dict` plus the uncertainty and the ARX fit."""
        return {**self.as_dict(), **(self.uncertainty or {})}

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
    step_se = []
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
            p, pcov = curve_fit(f, tt, seg, p0=[seg[0], w0_guess, K_PAPER, TAU_PAPER],
                                bounds=([-np.inf, -np.inf, 0.0, 1e-3], [np.inf, np.inf, 10.0, 2.0]))
            per_step.append({"wheel": side, "u_from_v": float(volts[k0 - 1]), "u_to_v": float(volts[k0]), "du_effective_v": du_s,
                             "K": float(p[2]), "tau": float(p[3]), "w0_rad_s": float(p[1])})
            se = np.sqrt(np.clip(np.diag(pcov), 0.0, None)) if np.all(np.isfinite(pcov)) else np.full(4, np.nan)
            step_se.append((float(se[2]), float(se[3])))
    K = float(np.mean([s["K"] for s in per_step]))
    tau = float(np.mean([s["tau"] for s in per_step]))
    theta_end = tr.theta[-1]
    slip = float(np.max(np.abs(100.0 * (theta_end - tr.y[-1]) / theta_end))) if np.all(theta_end) else 0.0
    unc = {"K_ci95": _bootstrap_ci([s["K"] for s in per_step]),
           "tau_ci95": _bootstrap_ci([s["tau"] for s in per_step]),
           "per_step_se": [{"K_se": a, "tau_se": b} for a, b in step_se],
           "arx": {side: arx_fit(u_eff[:, j], tr.y[:, j], ts) for j, side in enumerate(("left", "right"))}}
    return IdentResult(K=K, tau=tau, per_step=per_step, slip_pct=slip, timestep=plant.timestep, trace=tr,
                       uncertainty=unc)


def _bootstrap_ci(values, n: int = 2000, seed: int = 0) -> list[float]:
    """95 % percentile-bootstrap interval of the mean of ``values`` (resampling the steps; seeded)."""
    v = np.asarray(values, dtype=float)
    rng = np.random.default_rng(seed)
    means = v[rng.integers(0, len(v), size=(n, len(v)))].mean(axis=1)
    return [float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))]


def arx_fit(u, y, ts: float) -> dict:
    r"""Least-squares fit of the CARIMA structure of Eq. (11) to sampled input/output data.

    For G(s) = K / (s (tau s + 1)) under zero-order hold the sampled model is
    :math:`\Delta y_k = p \Delta y_{k-1} + b_1 u_{k-1} + b_2 u_{k-2}` with
    :math:`p = e^{-T_s/\tau}` and :math:`b_1 + b_2 = K T_s (1 - p)`; the fit is linear in
    (p, b_1, b_2), so it works on open- or closed-loop data (the input must excite the plant).
    Returns the discrete coefficients and the K [rad/s/V] and tau [s] they imply.

    References
    ----------
    Ljung, *System Identification*, 2nd ed., 1999, section 7.3 (linear regressions, ARX).
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    dy = np.diff(y)
    X = np.column_stack([dy[:-1], u[1:-1], u[:-2]])
    rhs = dy[1:]
    theta, *_ = np.linalg.lstsq(X, rhs, rcond=None)
    p, b1, b2 = (float(v) for v in theta)
    if not 0.0 < p < 1.0:
        return {"p": p, "b1": b1, "b2": b2, "K": float("nan"), "tau": float("nan")}
    tau = -ts / np.log(p)
    K = (b1 + b2) / (ts * (1.0 - p))
    return {"p": p, "b1": b1, "b2": b2, "K": float(K), "tau": float(tau)}


# -- identify, then design ------------------------------------------------------------------------------
_DESIGN_CACHE: dict = {}


def saved_model(ident: IdentResult, run_keys: dict, mjcf_sha256: str | None) -> dict:
    """The content of ``wmr-sim identify --save FILE``: K, tau, their intervals, the steps, the robot."""
    return {"format": "wmr-sim identified model 1", "K": ident.K, "tau": ident.tau,
            "K_ci95": (ident.uncertainty or {}).get("K_ci95"), "tau_ci95": (ident.uncertainty or {}).get("tau_ci95"),
            "per_step": ident.per_step, "timestep_s": ident.timestep, "run_keys": run_keys,
            "mjcf_sha256": mjcf_sha256}


def load_saved_model(path) -> tuple[float, float]:
    """K and tau of a file written by ``identify --save`` (ConfigError naming the file otherwise)."""
    import json
    import math
    from pathlib import Path
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"design.model: file not found: {p} (expected 'paper', 'identified' or a file of "
                          f"`wmr-sim identify --save`)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"design.model {p}: not a model file of `wmr-sim identify --save`: {exc}") from None
    K, tau = (doc.get(k) if isinstance(doc, dict) else None for k in ("K", "tau"))
    ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0 for v in (K, tau))
    if not ok:
        raise ConfigError(f"design.model {p}: expected finite K > 0 and tau > 0, got K={K!r}, tau={tau!r}")
    return float(K), float(tau)


def design_model_for(rd, kind: str):
    """The design model of a run with ``design.model`` = "identified" or a saved file: Eq. (5)'s
    structure with the identified K and tau, discretised at Ts (both cached in this process: per robot or file
    version, and per (K, tau); the model's arrays are read-only)."""
    from controllers.models import eq5_model
    if kind == "identified":
        from .run.definition import canonical_json
        key = ("identified", canonical_json(rd.plant_config))
        if key not in _DESIGN_CACHE:
            if rd.plant_kind != "mujoco":
                raise ConfigError("design.model = 'identified': identification runs on the MuJoCo robot; "
                                  "with plant.kind = 'linear' give plant.K and plant.tau, or a saved model")
            from .run.simulate import build_plant
            r = identify(build_plant(rd))
            _DESIGN_CACHE[key] = (r.K, r.tau)
        K, tau = _DESIGN_CACHE[key]
    else:
        from pathlib import Path
        p = Path(kind)
        key = ("file", str(p.resolve()), p.stat().st_mtime_ns if p.is_file() else None)
        if key not in _DESIGN_CACHE:
            _DESIGN_CACHE[key] = load_saved_model(p)      # read once per file version, not per build
        K, tau = _DESIGN_CACHE[key]
    return eq5_model(float(K), float(tau)), {"model": kind, "K": K, "tau": tau}
