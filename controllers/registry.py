"""Build a controller by name from a tuning dict (values typed or as CLI strings).

Names and parameters (the paper's names; defaults are the paper's):

========  ==========================================================================
name      parameters
========  ==========================================================================
pid       kp [V/rad], tau_i [s], tau_d [s], n, umax [V], constrained (anti-windup)
gpc       ny, nu, na, lam, umax [V], constrained (QP), dumax [V/sample or none], solver
lqmpc     r, nc, na, umax [V], constrained (QP on the MCAS; false = saturation only), solver
lqmpc-    r, nc, na, wh (extra heading weight; 0 = two decoupled lqmpc laws), umax [V],
mimo      constrained, solver, observer ("output": independent model, Eqs. 30-31;
          "input": Kalman filter with an input disturbance): ONE coupled law for both
          wheels (beyond the paper)
gpc       + tpole (T-filter pole in [0, 1); 0 = no filter), tord (T-filter order)
========  ==========================================================================

``build`` returns one controller; for a coupled (MIMO) law (``is_mimo(name)``)
that one object drives both wheels, otherwise each wheel needs its own:
``build_loop(name, params)`` returns what :func:`wmr_sim.loop.run_closed_loop`
takes in either case (one coupled law, or a list of two).

Every controller saturates its output to +-umax. ``constrained`` means the
law itself accounts for the bound: PID anti-windup tracking (Eq. 7), GPC QP
(Eqs. 22-24), LQ-MPC QP on the MCAS (Eq. 47). For LQ-MPC, ``constrained =
false`` is the paper's "saturation only" mode (section 6.3).
"""
from __future__ import annotations

import math

from .base import Controller
from .errors import TuningError, check_bool, check_int
from .gpc import GPC, GPC_DEFAULTS
from .lqmpc import LQMPC, LQMPC_DEFAULTS
from .lqmpc_mimo import LQMPC_MIMO_DEFAULTS, OBSERVERS, LQMPCMIMO
from .models import DiscreteModel
from .pid import PID, PID_DEFAULTS
from .qp import SOLVERS

__all__ = ["build", "build_loop", "is_mimo", "parse_params", "parse_value", "CONTROLLERS", "PARAM_KINDS",
           "PARAM_CHOICES", "defaults"]

CONTROLLERS = {"pid": PID, "gpc": GPC, "lqmpc": LQMPC, "lqmpc-mimo": LQMPCMIMO}

#: Kind of each parameter: "int", "real", "bool", "real_or_none", "solver" (a QP back-end, one of
#: controllers.qp.SOLVERS), "choice" (one of PARAM_CHOICES[name][param]).
PARAM_KINDS = {
    "pid": {"kp": "real", "tau_i": "real", "tau_d": "real", "n": "real", "umax": "real", "constrained": "bool"},
    "gpc": {"ny": "int", "nu": "int", "na": "int", "lam": "real", "umax": "real", "constrained": "bool",
            "dumax": "real_or_none", "solver": "solver", "tpole": "real", "tord": "int"},
    "lqmpc": {"r": "real", "nc": "int", "na": "int", "umax": "real", "constrained": "bool", "solver": "solver"},
    "lqmpc-mimo": {"r": "real", "nc": "int", "na": "int", "wh": "real", "umax": "real", "constrained": "bool",
                   "solver": "solver", "observer": "choice"},
}

#: Allowed values of each "choice" parameter.
PARAM_CHOICES = {"lqmpc-mimo": {"observer": OBSERVERS}}

_DEFAULTS = {"pid": PID_DEFAULTS, "gpc": GPC_DEFAULTS, "lqmpc": LQMPC_DEFAULTS, "lqmpc-mimo": LQMPC_MIMO_DEFAULTS}


def is_mimo(name: str) -> bool:
    """Whether controller ``name`` is one coupled law for both wheels (build one, not two)."""
    _check_name(name)
    return bool(getattr(CONTROLLERS[name], "mimo", False))


def defaults(name: str) -> dict:
    """The paper's default tuning of controller ``name``."""
    _check_name(name)
    return dict(_DEFAULTS[name])


def _check_name(name) -> None:
    if name not in CONTROLLERS:
        raise TuningError(f"name: expected one of {sorted(CONTROLLERS)}, got {name!r}")


def parse_value(param: str, value, kind: str, choices=None):
    """Convert one value, possibly a CLI string (``"28"``, ``"0.045"``, ``"true"``, ``"none"``).

    Non-string values are returned unchanged (they are range-checked by the
    controller). A "choice" must be one of ``choices`` (matched case-insensitively).
    Raises :class:`TuningError` naming ``param``.
    """
    if kind == "choice":
        allowed = tuple(choices or ())
        s = value.strip().lower() if isinstance(value, str) else value
        if s not in allowed:
            raise TuningError(f"{param}: expected one of {allowed}, got {value!r}")
        return s
    if not isinstance(value, str):
        return value
    s = value.strip()
    if kind == "bool":
        return check_bool(param, s)
    if kind == "solver":
        if s.lower() not in SOLVERS:
            raise TuningError(f"{param}: expected one of {SOLVERS}, got {value!r}")
        return s.lower()
    if kind == "real_or_none" and s.lower() in ("none", "null", "", "inf"):
        return None
    if kind == "int":
        try:
            return int(s)
        except ValueError:
            try:
                f = float(s)
            except ValueError:
                raise TuningError(f"{param}: expected an integer, got {value!r} (str)") from None
            return check_int(param, f)
    try:
        f = float(s)
    except ValueError:
        raise TuningError(f"{param}: expected a finite real number, got {value!r} (str)") from None
    if not math.isfinite(f):
        raise TuningError(f"{param}: expected a finite real number, got {value!r}")
    return f


def parse_params(name: str, params: dict | None) -> dict:
    """Typed tuning dict for controller ``name`` from ``params`` (values may be strings).

    Unknown parameter names raise :class:`TuningError` listing the allowed ones.
    Values are converted, not yet range-checked (the controller does that).
    """
    _check_name(name)
    kinds = PARAM_KINDS[name]
    out = {}
    for k, v in (params or {}).items():
        if k not in kinds:
            raise TuningError(f"{name}: unknown parameter {k!r}; expected one of {sorted(kinds)}")
        out[k] = parse_value(k, v, kinds[k], PARAM_CHOICES.get(name, {}).get(k))
    return out


def build(name: str, params: dict | None = None, model: DiscreteModel | None = None) -> Controller:
    """Build controller ``name`` in {"pid", "gpc", "lqmpc", "lqmpc-mimo"} with tuning ``params``.

    For "lqmpc-mimo" the result is ONE coupled law for both wheels (``mimo = True``,
    ``step2``); see :func:`is_mimo` and :func:`build_loop`.

    Parameters
    ----------
    name : str
        Controller name.
    params : dict, optional
        Tuning by the paper's names (see the module docstring); missing ones
        take the paper's defaults; string values are parsed (CLI).
    model : DiscreteModel, optional
        Design model (default: Eq. 5 discretised at Ts = 0.01 s).

    Returns
    -------
    Controller
        Its ``params`` property gives every effective value.

    Raises
    ------
    TuningError
        Unknown name or parameter, value out of range, non-finite or wrongly typed.
    """
    typed = parse_params(name, params)
    kw = {k: v for k, v in _DEFAULTS[name].items()}
    kw.update(typed)
    if kw.get("constrained") is not None:
        kw["constrained"] = check_bool("constrained", kw["constrained"])
    return CONTROLLERS[name](model=model, **kw)


def build_loop(name: str, params: dict | None = None, model: DiscreteModel | None = None):
    """What :func:`wmr_sim.loop.run_closed_loop` takes for controller ``name``.

    One coupled law for a MIMO controller (:func:`is_mimo`), else a list of two
    independent SISO controllers (left, right) with the same tuning.
    """
    if is_mimo(name):
        return build(name, params, model)
    return [build(name, params, model), build(name, params, model)]
