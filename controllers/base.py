"""The one small interface every controller implements.

A controller is built from a :class:`~controllers.models.DiscreteModel` and a
tuning, is reset before a run, and at each sample k maps the measured output
y_k [rad] and a preview of the reference to a voltage u_k [V].

Preview convention (shared with :mod:`wmr_sim.loop`)
-----------------------------------------------------
``r_preview`` has length ``controller.preview`` and holds
``[r_k, r_{k+1}, ..., r_{k+n_a}]``: the reference at the current sample and
the next n_a samples (n_a = ``preview - 1``). Beyond the last element the
reference is taken to stay at its last known value (paper, Eq. 38).
"""
from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from .errors import NonFiniteError


class Controller(ABC):
    """Abstract controller running at a fixed sample time.

    Attributes
    ----------
    ts : float
        Sample time [s].
    preview : int
        Number of reference samples asked of the runner, ``n_a + 1`` (>= 1).
    fallbacks : int
        Number of samples at which a QP was not solved and the documented
        fallback law was applied instead (0 for unconstrained laws).
    """

    ts: float
    preview: int = 1
    fallbacks: int = 0

    @abstractmethod
    def reset(self, y0: float = 0.0, u0: float = 0.0) -> None:
        """Reset the internal state to rest at output ``y0`` [rad] and input ``u0`` [V]."""

    @abstractmethod
    def step(self, y: float, r_preview: np.ndarray) -> float:
        """Return the voltage u_k [V] for measured output ``y`` [rad] and the reference preview."""

    @property
    def params(self) -> dict:
        """Every effective tuning value, by the paper's parameter names."""
        return {}

    def _use_model(self, model) -> None:
        """Design on ``model`` (default: Eq. 5 discretised at Ts = 0.01 s); ``ts`` is its sample time."""
        from .models import discretise
        self.model = model if model is not None else discretise()
        self.ts = float(self.model.ts)


def saturate(u: float, umax: float, y, r_preview) -> float:
    """``u`` limited to [-umax, umax]; :class:`NonFiniteError` if it is nan (a non-finite ``y`` or reference).

    Hot path: ``r_preview`` is only read to word the error.
    """
    if u > umax:
        return umax
    if u < -umax:
        return -umax
    if u != u:
        raise NonFiniteError(f"y, r_preview: expected finite values, got y={y!r}, r_k={r_preview[0]!r}")
    return u
