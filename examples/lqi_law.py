"""An outside controller for wmr-sim, written against the contract only (docs/controllers.md).

``LQI``: discrete linear-quadratic servo with integral action (an LQR on the
design model augmented with the integral of the tracking error), a predictive
state observer, saturation at +-umax and conditional integration as
anti-windup. It imports numpy and scipy, never wmr_sim or controllers.

Use it::

    PYTHONPATH=examples wmr-sim run --controller lqi_law:LQI --param r=0.05 --plant linear
    PYTHONPATH=examples wmr-sim check examples/lqi_check.toml

References
----------
Franklin, Powell, Workman, *Digital Control of Dynamic Systems*, 3rd ed., 1998,
section 8.4 (integral control) and 8.2 (prediction estimators).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.linalg import solve_discrete_are


class LQI:
    """u_k = -K_x (x^_k - x_r r_k) - K_i xi_k, saturated; xi_{k+1} = xi_k + Ts (y_k - r_k).

    Parameters
    ----------
    model : the design model (``A``, ``B``, ``C``, ``ts``; wmr-sim passes the paper's Eq. 5 at 100 Hz)
    q_angle, q_int : weights on the angle error [1/rad^2] and on its integral [1/(rad s)^2]
    r : weight on the voltage [1/V^2]
    umax : voltage bound [V]
    observer_pole : pole of the prediction observer (both, in (0, 1))
    """

    DEFAULTS = {"q_angle": 5.0, "q_int": 0.2, "r": 0.2, "umax": 12.0, "observer_pole": 0.5}
    preview = 1                                   # needs r_k only

    def __init__(self, model, q_angle=5.0, q_int=0.2, r=0.2, umax=12.0, observer_pole=0.5):
        for name, v in (("q_angle", q_angle), ("q_int", q_int), ("r", r), ("umax", umax)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{name}: expected a finite number > 0, got {v!r}")
        if not (isinstance(observer_pole, (int, float)) and 0 < observer_pole < 1):
            raise ValueError(f"observer_pole: expected a number in (0, 1), got {observer_pole!r}")
        A, B, C = (np.atleast_2d(np.asarray(m, float)) for m in (model.A, model.B, model.C))
        B = B.reshape(-1, 1)
        C = C.reshape(1, -1)
        n = A.shape[0]
        self.ts = float(model.ts)
        self.umax = float(umax)
        self._p = {"q_angle": float(q_angle), "q_int": float(q_int), "r": float(r), "umax": self.umax,
                   "observer_pole": float(observer_pole)}
        # Rest state for an output r: (A - I) x = 0, C x = r  (a type-1 plant has one).
        self._xr = np.linalg.lstsq(np.vstack([A - np.eye(n), C]), np.r_[np.zeros(n), 1.0], rcond=None)[0]
        # Augmented model [x; xi], xi_{k+1} = xi_k + ts C x_k.
        Aa = np.block([[A, np.zeros((n, 1))], [self.ts * C, np.ones((1, 1))]])
        Ba = np.vstack([B, [[0.0]]])
        Q = np.zeros((n + 1, n + 1))
        Q[:n, :n] = q_angle * C.T @ C
        Q[n, n] = q_int
        P = solve_discrete_are(Aa, Ba, Q, np.array([[r]]))
        K = np.linalg.solve(np.array([[r]]) + Ba.T @ P @ Ba, Ba.T @ P @ Aa)
        self._kx, self._ki = K[0, :n], float(K[0, n])
        # Prediction observer x^_{k+1} = A x^_k + B u_k + L (y_k - C x^_k), poles at observer_pole (Ackermann).
        O = np.vstack([C @ np.linalg.matrix_power(A, i) for i in range(n)])
        charpoly = np.poly(np.full(n, observer_pole))
        phi = sum(c * np.linalg.matrix_power(A, n - i) for i, c in enumerate(charpoly))
        self._L = (phi @ np.linalg.solve(O, np.eye(n)[:, -1])).reshape(-1)
        self._A, self._B, self._C = A, B.reshape(-1), C.reshape(-1)
        self.reset()

    def reset(self, y0=0.0, u0=0.0):
        self._x = self._xr * float(y0)
        self._xi = 0.0

    def step(self, y, r_preview):
        r = float(r_preview[0])
        x = self._x
        u_lin = -float(self._kx @ (x - self._xr * r)) - self._ki * self._xi
        u = min(max(u_lin, -self.umax), self.umax)
        if u == u_lin or (u_lin > u) != (y - r < 0):     # conditional integration (anti-windup)
            self._xi += self.ts * (y - r)
        self._x = self._A @ x + self._B * u + self._L * (y - float(self._C @ x))
        return u

    @property
    def params(self):
        return dict(self._p)
