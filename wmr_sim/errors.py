"""Exception hierarchy of :mod:`wmr_sim`.

Every message names what was wrong, where, what was expected and what was
received. The CLI turns any :class:`WmrSimError` (and any
:class:`controllers.ControllerError`) into one line on stderr and exit code 2.
"""
from __future__ import annotations


class WmrSimError(Exception):
    """Base class of every error raised by :mod:`wmr_sim`."""


class ModelError(WmrSimError, ValueError):
    """A missing, malformed or incomplete MJCF model."""


class ConfigError(WmrSimError, ValueError):
    """An invalid run configuration (control period, set point, option)."""


class InputError(WmrSimError, ValueError):
    """An invalid input at run time, e.g. a non-finite voltage."""


class SimulationDiverged(WmrSimError, RuntimeError):
    """MuJoCo reported a numerical instability (e.g. BADQACC) or the state became non-finite."""
