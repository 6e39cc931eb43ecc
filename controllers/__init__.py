"""Controllers of the paper (PID, GPC, LQ-MPC), independent of MuJoCo.

This package imports numpy, scipy, control and osqp only; never mujoco or
``wmr_sim``.
"""
from .base import Controller
from .errors import ControllerError, SolverError, TuningError
from .models import K_PAPER, TAU_PAPER, TS_PAPER, DiscreteModel, black_box_tf, discretise

__all__ = [
    "Controller", "ControllerError", "SolverError", "TuningError",
    "DiscreteModel", "black_box_tf", "discretise", "K_PAPER", "TAU_PAPER", "TS_PAPER",
]
