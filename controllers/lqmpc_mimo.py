"""Coupled (MIMO) dual-mode LQ-MPC of both wheels in one law (beyond the paper).

The paper's conclusion (section 8) names as "the major weakness" of its design
that both motors run the same SISO law independently: a disturbance on one
wheel is corrected by that wheel alone and the robot turns. This law drives
both motors from one two-input, two-output model so that a heading error is
corrected by both wheels.

References
----------
Huynh, Verlinden, Vande Wouwer (2017), "Comparative Application of Model
Predictive Control Strategies to a Wheeled Mobile Robot", J. Intell. Robot.
Syst., section 6 (Eqs. 25-47) and section 8. J. A. Rossiter, "Model-Based
Predictive Control: A Practical Approach", CRC Press, 2003. Gilbert, Tan
(1991), IEEE TAC 36(9).

Model
-----
The two wheel models of Eq. (5) (same realisation as :mod:`controllers.lqmpc`,
x_i = [wheel angle, wheel speed]) stacked::

    x = [x_l; x_r] (4),  u = [u_l; u_r] (2 V),  y = [theta_l; theta_r] = C x,
    A = diag(A_l, A_r),  B = diag(B_l, B_r),  C = diag(C_l, C_r).

Cost and coupling weight ``wh``
-------------------------------
The robot's travelled distance and heading, in wheel-angle units, are
``y_s = (theta_l + theta_r) / 2`` and ``y_h = theta_r - theta_l``. The stage
cost on the output error e = y - r is::

    e' Q_y e = e_l^2 + e_r^2 + wh (e_r - e_l)^2 = 2 e_s^2 + (1/2 + wh) e_h^2,

i.e. ``Q_y = I + wh [[1, -1], [-1, 1]]`` in wheel coordinates, or
``W = diag(2, 1/2 + wh)`` on (distance, heading): ``wh`` is the *extra* weight
on the heading error. ``wh = 0`` is exactly the decoupled cost (two SISO laws
of :mod:`controllers.lqmpc`, Q = C' C and R per wheel); W = diag(1, 1) on
(distance, heading) would *not* be (it is Q_y = [[1.25, -0.75], [-0.75, 1.25]]).
Since both wheel models are equal, the common (distance) mode sees the same
weight ratio for every wh; only the differential (heading) mode is tightened:
its effective input weight is R / (1 + 2 wh).

Everything else is :mod:`controllers.lqmpc` with vectors: LQR K = dlqr(A, B,
C' Q_y C, r I), steady state x_ss = K_xr (r - d), the autonomous model in
deviations from the last previewed references (n_c moves of 2 inputs and the
n_a-sample preview of both references), the cost matrix from a Lyapunov
equation, the independent-model disturbance estimate per wheel (or, with
observer="input", a Kalman filter per wheel estimating an input disturbance d_u), saturation
only or a QP on the maximal controlled admissible set of both voltages.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from scipy.linalg import block_diag, solve_discrete_are, solve_discrete_lyapunov

from .base import Controller, saturate
from .errors import SolverError, TuningError, check_real
from .lqmpc import _lp_max, set_lq_tuning, steady_state_map
from .models import DiscreteModel, paper_model
from .qp import DenseQP

__all__ = ["LQMPCMIMO", "LQMPC_MIMO_DEFAULTS", "OBSERVERS", "stacked_model", "heading_weight_matrix",
           "autonomous_model_mimo", "lqmpc_mimo_design", "mcas_mimo", "input_observer_gain",
           "augmented_model", "SIGMA_Y", "SIGMA_D"]

#: Disturbance estimators: "output" = independent model, d = y - C x^ (Eqs. 30-31, the paper's);
#: "input" = Kalman filter on [angle, speed, input disturbance d_u] per wheel.
OBSERVERS = ("output", "input")
#: Input observer, measurement noise [rad]: the odometer quantisation, one count q = 1.64 mrad of
#: wheel angle, uniform rounding error, standard deviation q / sqrt(12).
SIGMA_Y = 1.64e-3 / math.sqrt(12.0)
#: Input observer, process noise [V per sample]: random-walk step of the input disturbance d_u
#: (docs/controllers.md: chosen on the MuJoCo braking scenarios against rest chatter).
SIGMA_D = 0.03

#: Largest control horizon of the coupled law (two inputs: its MCAS for n_c = 50 takes about 3 s to build here).
NC_MAX_MIMO = 50

#: Defaults: the paper's LQ-MPC tuning per wheel (R = 0.045, n_c = 1, n_a = 18), 12 V, the heading
#: weight chosen on the MuJoCo braking scenario, and the input-disturbance observer, which holds the
#: heading under a one-wheel braking torque better than every decoupled law (docs/controllers.md);
#: observer="output" is the paper's (Rossiter's) estimate, with which wh = 0 is exactly two lqmpc laws.
LQMPC_MIMO_DEFAULTS = {"r": 0.045, "nc": 1, "na": 18, "wh": 4.0, "constrained": False, "umax": 12.0,
                       "solver": "daqp", "observer": "input"}


def heading_weight_matrix(wh: float) -> np.ndarray:
    r"""Output weight :math:`Q_y = I + w_h t t^T`, t = [-1, 1] (wheel coordinates).

    Equal to W = diag(2, 1/2 + wh) on (distance y_s = (theta_l + theta_r)/2,
    heading y_h = theta_r - theta_l); ``wh = 0`` is the decoupled cost.
    """
    t = np.array([-1.0, 1.0])
    return np.eye(2) + float(wh) * np.outer(t, t)


def stacked_model(models) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """Block-diagonal A, B, C of the two wheel models and the stacked K_xr (Eq. 32 per wheel).

    Returns ``A (4, 4), B (4, 2), C (2, 4), Kxr (4, 2), Kur (2, 2), ts``.
    """
    ml, mr = models
    if abs(ml.ts - mr.ts) > 1e-15:
        raise TuningError(f"model: expected equal sample times for both wheels, got {ml.ts} and {mr.ts}")
    mats = []
    for m in (ml, mr):
        A, B, C = (np.asarray(v, float) for v in (m.A, m.B, m.C))
        Kxr, Kur = steady_state_map(A, B.reshape(-1, 1), C.reshape(1, -1))
        mats.append((A, B.reshape(-1, 1), C.reshape(1, -1), Kxr.reshape(-1, 1), Kur))
    A = block_diag(mats[0][0], mats[1][0])
    B = block_diag(mats[0][1], mats[1][1])
    C = block_diag(mats[0][2], mats[1][2])
    Kxr = block_diag(mats[0][3], mats[1][3])
    Kur = np.diag([mats[0][4], mats[1][4]])
    return A, B, C, Kxr, Kur, float(ml.ts)


def augmented_model(A, B, C) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One wheel with a constant input disturbance: x_a = [x; d_u], x+ = A x + B (u + d_u), d_u+ = d_u.

    Returns ``A_aug (n+1, n+1), B_aug (n+1, 1), C_aug (1, n+1)``. Observable for this plant: an
    input disturbance is observable unless the model has a zero at z = 1 (it has a pole there).
    """
    A = np.asarray(A, float)
    n = A.shape[0]
    B = np.asarray(B, float).reshape(n, 1)
    C = np.asarray(C, float).reshape(1, n)
    Aa = np.block([[A, B], [np.zeros((1, n)), np.ones((1, 1))]])
    Ba = np.vstack([B, np.zeros((1, 1))])
    Ca = np.hstack([C, np.zeros((1, 1))])
    return Aa, Ba, Ca


def input_observer_gain(A, B, C, sigma_y: float = SIGMA_Y, sigma_d: float = SIGMA_D) -> dict:
    r"""Steady-state Kalman gain of one wheel's augmented model (:func:`augmented_model`).

    Noise model: the disturbance is a random walk, :math:`d_{u,k+1} = d_{u,k} + w_k`,
    :math:`w \sim N(0, \sigma_d^2)` [V]; the angle and speed states carry no process noise
    (the model's own error shows up as d_u); the measured angle carries the quantisation
    error, :math:`v \sim N(0, \sigma_y^2)`. The prior covariance P solves the DARE
    ``solve_discrete_are(A_aug', C_aug', Q_n, R_n)``; the filter ("current estimator") gain
    is :math:`M = P C^T (C P C^T + R_n)^{-1}` and the predictor gain :math:`L = A_{aug} M`.

    Returns
    -------
    dict
        ``M`` (n+1,): measurement update :math:`\hat x_{k|k} = \hat x_{k|k-1} + M (y_k - C \hat x_{k|k-1})`;
        ``L`` (n+1, 1); ``P``; ``A``, ``B``, ``C`` of the augmented model; ``poles``: the
        eigenvalues of :math:`A_{aug} - L C_{aug}` (the estimation error dynamics).
    """
    sigma_y = check_real("sigma_y", sigma_y, lo=0.0, lo_open=True, unit="rad")
    sigma_d = check_real("sigma_d", sigma_d, lo=0.0, lo_open=True, unit="V")
    Aa, Ba, Ca = augmented_model(A, B, C)
    n1 = Aa.shape[0]
    Qn = np.zeros((n1, n1))
    Qn[-1, -1] = sigma_d ** 2
    Rn = np.array([[sigma_y ** 2]])
    P = solve_discrete_are(Aa.T, Ca.T, Qn, Rn)
    P = 0.5 * (P + P.T)
    M = (P @ Ca.T / float((Ca @ P @ Ca.T + Rn)[0, 0])).ravel()
    L = Aa @ M.reshape(-1, 1)
    poles = np.linalg.eigvals(Aa - L @ Ca)
    if not np.all(np.abs(poles) < 1.0):
        raise SolverError(f"input observer: error dynamics not stable (poles {poles})")
    return {"M": M, "L": L, "P": P, "A": Aa, "B": Ba, "C": Ca, "poles": poles}


def autonomous_model_mimo(A, B, K, Kxr, Kur, nc: int, na: int):
    """Autonomous model of the dual-mode law with m inputs and p previewed references.

    ``Z = [x~ (n); c_0, ..., c_{nc-1} (m each); rho_0, ..., rho_{na-2} (p each)]`` with
    ``x~ = x - K_xr (r_inf - d)`` and ``rho_i = r_{k+1+i} - r_inf`` (deviation form of
    Eqs. 39-42, as in :func:`controllers.lqmpc.autonomous_model`).

    Returns
    -------
    Psi : (nz, nz)
    KZ : (m, nz)
        u_k - u_ss(r_inf) = KZ @ Z_k (Eq. 42).
    Gx : (n, nz), Gu : (m, nz)
        Stage-cost rows x_{k+1} - x_ss(r_{k+1}) and u_k - u_ss(r_{k+1}) (Eq. 37).
    """
    n, m = B.shape
    p = Kxr.shape[1]
    nr = max(na - 1, 0)
    ic, ir = n, n + m * nc
    nz = ir + p * nr
    Phi = A - B @ K                                                        # Phi = A - B K
    Psi = np.zeros((nz, nz))
    Psi[:n, :n] = Phi
    Psi[:n, ic:ic + m] = B                                                 # Eq. (36): + B c_k
    Psi[ic:ir, ic:ir] = np.kron(np.eye(nc, k=1), np.eye(m))                # c shift, c_{k+nc} = 0 (Eq. 28)
    KZ = np.zeros((m, nz))
    KZ[:, :n] = -K                                                         # Eq. (42)
    KZ[:, ic:ic + m] = np.eye(m)
    Gx = np.zeros((n, nz))
    Gx[:, :n] = Phi
    Gx[:, ic:ic + m] = B
    Gu = np.zeros((m, nz))
    Gu[:, :n] = -K
    Gu[:, ic:ic + m] = np.eye(m)
    if nr:
        Psi[:n, ir:ir + p] = (np.eye(n) - Phi) @ Kxr                       # Eq. (36): (I - Phi) K_xr rho_0
        Psi[ir:, ir:] = np.kron(np.eye(nr, k=1), np.eye(p))                # Eq. (39): D_R (nilpotent here)
        KZ[:, ir:ir + p] = K @ Kxr + Kur                                   # Eq. (37)
        Gx[:, ir:ir + p] = -Phi @ Kxr
        Gu[:, ir:ir + p] = K @ Kxr
    return Psi, KZ, Gx, Gu


@functools.lru_cache(maxsize=32)
def _design_cached(key, n, m, r, wh, nc, na):
    A = np.array(key[0]).reshape(n, n)
    B = np.array(key[1]).reshape(n, m)
    C = np.array(key[2]).reshape(m, n)
    Kxr = np.array(key[3]).reshape(n, m)
    Kur = np.array(key[4]).reshape(m, m)
    return _design(A, B, C, Kxr, Kur, r, wh, nc, na)


def lqmpc_mimo_design(A, B, C, Kxr, Kur, r: float, wh: float, nc: int, na: int) -> dict:
    """Offline matrices of the coupled law: K (dlqr), Psi, K_Z, S and the gains of Eq. (45) (cached)."""
    arrs = [np.asarray(v, float) for v in (A, B, C, Kxr, Kur)]
    key = tuple(tuple(a.ravel().tolist()) for a in arrs)
    return _design_cached(key, arrs[0].shape[0], arrs[1].shape[1], float(r), float(wh), int(nc), int(na))


def _design(A, B, C, Kxr, Kur, r, wh, nc, na):
    import control as ct   # lazily: python-control takes ~1 s to import
    n, m = B.shape
    Qy = heading_weight_matrix(wh)
    Q = C.T @ Qy @ C                                                       # Q = C' Q_y C
    Rm = r * np.eye(m)
    K, P, _ = ct.dlqr(A, B, Q, Rm)                                         # LQR: u = -K x (Eq. 27)
    K = np.asarray(K, float).reshape(m, n)
    Psi, KZ, Gx, Gu = autonomous_model_mimo(A, B, K, Kxr, Kur, nc, na)
    W = Gx.T @ Q @ Gx + Gu.T @ Rm @ Gu
    S = solve_discrete_lyapunov(Psi.T, W)                                  # Psi' S Psi - S + W = 0 (Eqs. 43-44)
    S = 0.5 * (S + S.T)
    ic = slice(n, n + m * nc)
    Sc = S[ic, ic]
    Sxc = S[:n, ic]
    Scr = S[ic, n + m * nc:]
    Lx = -np.linalg.solve(Sc, Sxc.T)                                       # Eq. (45)
    Lr = -np.linalg.solve(Sc, Scr)
    return {"K": K, "P": np.asarray(P), "Q": Q, "Qy": Qy, "Psi": Psi, "KZ": KZ, "S": S, "Sc": Sc,
            "Sxc": Sxc, "Scr": Scr, "Lx": Lx, "Lr": Lr, "W": W, "Gx": Gx, "Gu": Gu}


# ---------------------------------------------------------------------------- MCAS
@functools.lru_cache(maxsize=16)
def _mcas_cached(key: tuple, nz: int, m: int, umax: float, max_steps: int, tol: float):
    Psi = np.array(key[0]).reshape(nz, nz)
    KZ = np.array(key[1]).reshape(m, nz)
    return _mcas(Psi, KZ, umax, max_steps, tol)


def mcas_mimo(Psi: np.ndarray, KZ: np.ndarray, umax: float, max_steps: int = 2000, tol: float = 1e-9) -> dict:
    r"""Maximal controlled admissible set of ``Z+ = Psi Z`` for ``|(K_Z)_i Z| <= umax``, every input i.

    :math:`O_\infty = \{Z : |(K_Z)_i \Psi^j Z| \le u_{max}\ \forall i, j \ge 0\}` (Gilbert & Tan 1991),
    built as :func:`controllers.lqmpc.mcas` does for one input: at each prediction step
    j the rows of all inputs are tested by an LP against the set so far; rows already
    implied are not added, and when every row of a step is implied the set is
    finitely determined (Psi is Schur). Remaining redundant rows are then removed one
    by one (LP each). Cached by the exact (Psi, K_Z, umax).

    Returns
    -------
    dict
        ``F`` (rows, nz) and ``t`` (rows,) of ``F Z <= t`` in +- pairs (first half +,
        second half -); ``input`` (rows,): which input each row bounds; ``j``: its
        prediction step; ``steps``: j* of Gilbert-Tan; ``rows_before``.
    """
    KZ = np.atleast_2d(np.asarray(KZ, float))
    key = (tuple(np.asarray(Psi, float).ravel().tolist()), tuple(KZ.ravel().tolist()))
    return _mcas_cached(key, int(Psi.shape[0]), int(KZ.shape[0]), float(umax), int(max_steps), float(tol))


def _implied(h, rows, umax, tol):
    Hs = np.array(rows)
    return _lp_max(h, np.vstack([Hs, -Hs]), umax * np.ones(2 * len(rows))) <= umax * (1 + tol)


def _mcas(Psi, KZ, umax, max_steps, tol):
    m = KZ.shape[0]
    rows = [KZ[i].copy() for i in range(m)]
    inp = list(range(m))
    jj = [0] * m
    H = KZ.copy()
    steps = None
    for j in range(1, max_steps + 1):
        H = H @ Psi
        new = [i for i in range(m) if not _implied(H[i], rows, umax, tol)]
        if not new:
            steps = j
            break
        for i in new:
            rows.append(H[i].copy())
            inp.append(i)
            jj.append(j)
    if steps is None:
        raise SolverError(f"MCAS: Gilbert-Tan did not terminate within {max_steps} prediction steps")
    rows_before = 2 * len(rows)
    keep = list(range(len(rows)))
    for i in reversed(range(len(rows))):
        others = [k for k in keep if k != i]
        if others and _implied(rows[i], [rows[k] for k in others], umax, tol):
            keep = others
    keep.sort()
    Hk = np.array([rows[k] for k in keep])
    F = np.vstack([Hk, -Hk])
    t = umax * np.ones(F.shape[0])
    which = np.array([inp[k] for k in keep] * 2)
    return {"F": F, "t": t, "input": which, "j": np.array([jj[k] for k in keep]), "steps": steps,
            "rows_before": rows_before}


# ---------------------------------------------------------------------------- the law
def _sparse_rows(M: np.ndarray) -> tuple:
    """Rows of M as tuples of (column, value) for its non-zeros (pure-Python hot path)."""
    return tuple(tuple((j, float(M[i, j])) for j in range(M.shape[1]) if M[i, j] != 0.0)
                 for i in range(M.shape[0]))


class LQMPCMIMO(Controller):
    r"""Coupled dual-mode LQ-MPC of both wheels (2 inputs, 2 outputs) with reference preview.

    Control law (as :class:`controllers.lqmpc.LQMPC`, with vectors): mode 1 for k < n_c,
    :math:`u = u_{ss} - K \tilde x + c` with n_c free moves :math:`c \in R^2` each; mode 2
    the 2x2 LQR :math:`K = \mathrm{dlqr}(A, B, C^T Q_y C, r I)`. The moves minimise the
    infinite-horizon cost :math:`J = Z^T S Z` (Lyapunov equation), unconstrained
    :math:`c = -S_c^{-1}(S_{cr}\rho + S_{xc}^T \tilde x)`, folded offline into one
    gain matrix on [x^, d, r_l preview, r_r preview].

    Output weight :math:`Q_y = I + w_h [[1, -1], [-1, 1]]` on the wheel-angle errors, i.e.
    :math:`W = \mathrm{diag}(2, 1/2 + w_h)` on (distance, heading) errors: ``wh`` is the
    extra heading weight; ``wh = 0`` gives exactly two decoupled SISO laws
    (:class:`~controllers.lqmpc.LQMPC` per wheel, same r, nc, na).

    Observer (``observer``):

    - ``"output"`` (the paper's): an independent model per wheel driven by the applied
      voltages, :math:`d = y - C \hat x` (one output disturbance per wheel, Eqs. 30-31);
      targets :math:`x_{ss} = K_{xr}(r - d)`. With ``wh = 0`` the law is exactly two
      :class:`~controllers.lqmpc.LQMPC`.
    - ``"input"``: a steady-state Kalman filter per wheel on the augmented state
      [angle, speed, d_u] with a constant (random-walk) input disturbance d_u [V]
      (:func:`input_observer_gain`; measured output the odometer angle); the law uses
      the filtered state and cancels the estimate, :math:`x_{ss} = K_{xr} r`,
      :math:`u_{ss} = K_{ur} r - \hat d_u`. A load torque on a wheel is then rejected by the
      observer (integral action on the input) instead of growing as a model mismatch.

    Modes (``constrained``): False (default) = saturation only, each voltage clipped to
    +-umax; True = a QP over the 2 n_c moves on the maximal controlled admissible set
    of both voltages (:func:`mcas_mimo`, cached). Fallback when the QP is infeasible or
    not solved: the clipped unconstrained law, counted in ``fallbacks``. The outputs are
    always finite and within +-umax.

    Interface: ``mimo = True``; :meth:`step2` ``(y_l, y_r, r_l_preview, r_r_preview) ->
    (u_l, u_r)``, each preview ``[r_k, ..., r_{k+n_a}]`` (``preview = na + 1``).

    Parameters
    ----------
    model : DiscreteModel or (DiscreteModel, DiscreteModel), optional
        Wheel model (both wheels) or (left, right); default Eq. (5) at 0.01 s.
    r : float
        Input weight per wheel R > 0 [1/V^2 relative to rad^2].
    nc : int
        Moves n_c >= 1 (2 variables each).
    na : int
        Preview n_a >= 0 of both references.
    wh : float
        Extra heading weight >= 0 (0 = decoupled).
    constrained : bool
        QP on the MCAS (True) or saturation only (False).
    umax : float
        Bound on both voltages [V] (> 0).
    solver : {"daqp", "osqp"}
        QP back-end.
    observer : {"output", "input"}
        Disturbance estimate (above).
    sigma_d : float
        Input observer: random-walk step of d_u per sample [V] (:data:`SIGMA_D`).
    sigma_y : float
        Input observer: measurement noise [rad] (:data:`SIGMA_Y`, one count / sqrt(12)).
    """

    mimo = True
    #: Defaults: the paper's LQ-MPC tuning plus the heading weight and observer (beyond the paper).
    DEFAULTS = LQMPC_MIMO_DEFAULTS
    PARAM_KINDS = {"r": "real", "nc": "int", "na": "int", "wh": "real", "umax": "real", "constrained": "bool",
                   "solver": "solver", "observer": "choice"}
    PARAM_CHOICES = {"observer": OBSERVERS}

    def __init__(self, model=None, r: float = LQMPC_MIMO_DEFAULTS["r"], nc: int = LQMPC_MIMO_DEFAULTS["nc"],
                 na: int = LQMPC_MIMO_DEFAULTS["na"], wh: float = LQMPC_MIMO_DEFAULTS["wh"],
                 constrained: bool = LQMPC_MIMO_DEFAULTS["constrained"], umax: float = LQMPC_MIMO_DEFAULTS["umax"],
                 solver: str = LQMPC_MIMO_DEFAULTS["solver"], observer: str = LQMPC_MIMO_DEFAULTS["observer"],
                 sigma_d: float = SIGMA_D, sigma_y: float = SIGMA_Y):
        if model is None:
            model = paper_model()
        models = (model, model) if isinstance(model, DiscreteModel) else tuple(model)
        if len(models) != 2 or not all(isinstance(m, DiscreteModel) for m in models):
            raise TuningError(f"model: expected a DiscreteModel or a (left, right) pair, got {model!r}")
        self.models = models
        set_lq_tuning(self, r, nc, na, constrained, umax, solver, nc_max=NC_MAX_MIMO)
        self.wh = check_real("wh", wh, lo=0.0)
        if observer not in OBSERVERS:
            raise TuningError(f"observer: expected one of {OBSERVERS}, got {observer!r}")
        self.observer = observer

        A, B, C, Kxr, Kur, ts = stacked_model(models)
        self.ts = ts
        self._B, self._C, self.Kxr, self.Kur = B, C, Kxr, Kur
        n, m = B.shape
        p = C.shape[0]
        self.n, self.m, self.p = n, m, p
        self.design = d = lqmpc_mimo_design(A, B, C, Kxr, Kur, self.r, self.wh, self.nc, self.na)
        self.K = d["K"]
        inp = observer == "input"
        self.obs = None
        if inp:
            # One Kalman filter per wheel on [angle, speed, d_u] (wheels' models are independent).
            self.obs = [input_observer_gain(mw.A, mw.B, mw.C, sigma_y, sigma_d) for mw in models]
            self.sigma_d, self.sigma_y = float(sigma_d), float(sigma_y)
            nw = n // m                                   # states per wheel
            self._obs_idx = tuple(tuple(range(i * nw, (i + 1) * nw)) for i in range(m))
            self._obs_M = tuple(tuple(float(v) for v in o["M"]) for o in self.obs)
        nr = max(self.na - 1, 0)
        na1 = self.preview
        # Measurement vector meas = [x^ (n), d (p), r_0 preview (na+1), r_1 preview (na+1)], where d is
        # the output disturbance ("output": x_ss = Kxr (r - d), u_ss = Kur (r - d), Eqs. 32-33) or the
        # input disturbance d_u ("input": x_ss = Kxr r, u_ss = Kur r - d_u, i.e. Eq. 32 with the
        # right-hand side [r; -B d_u]); the deviation model Psi, K_Z, S is the same for both.
        nm = n + p + p * na1

        def ridx(j, i):                          # r_j at preview index i (r_{k+i})
            return n + p + j * na1 + i

        Mx = np.zeros((n, nm))                   # x~ = x^ - Kxr (r_inf - d)
        Mx[:, :n] = np.eye(n)
        if not inp:
            Mx[:, n:n + p] = Kxr
        for j in range(p):
            Mx[:, ridx(j, self.na)] -= Kxr[:, j]
        Mr = np.zeros((p * nr, nm))              # rho_i = r_{k+1+i} - r_inf (time-major blocks of p)
        for i in range(nr):
            for j in range(p):
                Mr[i * p + j, ridx(j, 1 + i)] = 1.0
                Mr[i * p + j, ridx(j, self.na)] -= 1.0
        Mc = d["Lx"] @ Mx + d["Lr"] @ Mr         # Eq. (45): c = Mc @ meas
        Mu = np.zeros((m, nm))                   # u_ss(r_inf) = Kur (r_inf - d)  or  Kur r_inf - d_u
        Mu[:, n:n + p] = -np.eye(m) if inp else -Kur
        for j in range(p):
            Mu[:, ridx(j, self.na)] += Kur[:, j]
        KZ = d["KZ"]
        ic, ir = n, n + m * self.nc
        Mfree = np.vstack([Mx, Mr])
        KZfree = np.hstack([KZ[:, :ic], KZ[:, ir:]])
        G = Mu + KZfree @ Mfree + KZ[:, ic:ir] @ Mc   # Eq. (46): u = G @ meas
        self.gain = G
        self._mc0 = Mc[:m].copy()
        # Hot-path pieces: pure-Python rows for x^ and d, numpy rows for the previews.
        self._gx = _sparse_rows(G[:, :n])
        self._gd = tuple(tuple(float(v) for v in G[i, n:n + p]) for i in range(m))
        self._gr = tuple(tuple(np.ascontiguousarray(G[i, ridx(j, 0):ridx(j, 0) + na1]) for j in range(p))
                         for i in range(m))
        self._Arows = _sparse_rows(A)
        self._Bcols = _sparse_rows(B)           # B row i: (input, value)
        self._Crows = _sparse_rows(C)
        self._meas = np.zeros(nm)
        self.mcas = None
        self._qp = None
        if self.constrained:
            self.mcas = mc = mcas_mimo(d["Psi"], KZ, self.umax)
            F = mc["F"]
            half = F.shape[0] // 2
            Fc = F[:half, ic:ir]
            Ffree = np.hstack([F[:half, :ic], F[:half, ir:]])
            # QP in c: min 0.5 c'(2 Sc) c + (2 (Sxc' x~ + Scr rho))' c  s.t. -t <= Fc c + Ffree Zfree <= t
            self._Fc = np.ascontiguousarray(Fc)
            self._Fm = np.ascontiguousarray(Ffree @ Mfree)
            self._Gf = 2.0 * (np.hstack([d["Sxc"].T, d["Scr"]]) @ Mfree)
            self._qp = DenseQP(2.0 * d["Sc"], self._Fc, simple_bounds=False, solver=solver)
            self._t = mc["t"][:half].copy()
            # u_ss of the input each row bounds: the total voltage u_ss + K_Z Psi^j Z is bounded, so the
            # set F Z <= t (for u - u_ss) is shifted by u_ss (non-zero with Kur != 0 or the -d_u term).
            self._uss_rows = Mu[mc["input"][:half]]
            self._shift = bool(np.any(self.Kur)) or inp
            self._lo = np.empty(half)
            self._up = np.empty(half)
            self._f = np.empty(m * self.nc)
            self._off = np.empty(half)
        self.reset()

    @property
    def params(self) -> dict:
        return {"r": self.r, "nc": self.nc, "na": self.na, "wh": self.wh, "constrained": self.constrained,
                "umax": self.umax, "solver": self.solver, "observer": self.observer, "ts": self.ts,
                "mcas_rows": None if self.mcas is None else int(self.mcas["F"].shape[0])}

    @property
    def input_disturbance(self) -> tuple[float, float] | None:
        """Current estimate of the input disturbances (d_u,l, d_u,r) [V] ("input" observer), else None."""
        return None if self.obs is None else (float(self._du[0]), float(self._du[1]))

    def reset(self, y0=0.0, u0=0.0) -> None:
        """Rest at wheel angles ``y0`` (scalar for both, or (left, right)): x^ = K_xr y0, d = 0 (d_u = 0)."""
        y0 = np.broadcast_to(np.asarray(y0, float), (self.p,))
        self._x = [float(v) for v in self.Kxr @ y0]
        self._du = [0.0] * self.m
        self.fallbacks = 0
        self.max_violation = 0.0

    def step(self, y, r_preview):
        raise TypeError("LQMPCMIMO is one coupled law for both wheels: call step2(y_left, y_right, "
                        "r_left_preview, r_right_preview) (wmr_sim.loop does when the law has mimo = True)")

    def step2(self, y_left: float, y_right: float, r_left, r_right) -> tuple[float, float]:
        """Voltages (u_l, u_r) [V] for the measured wheel angles and both reference previews."""
        x = self._x
        cr = self._Crows
        d0 = float(y_left)
        for j, c in cr[0]:
            d0 -= c * x[j]
        d1 = float(y_right)
        for j, c in cr[1]:
            d1 -= c * x[j]                                               # Eq. (31): d = y - C x^
        if self.obs is not None:
            # Input observer, measurement update with the innovations d0, d1 (x^_k|k, d_u,k|k).
            x = list(x)
            du = self._du
            for w, e in ((0, d0), (1, d1)):
                Mw = self._obs_M[w]
                for i, j in enumerate(self._obs_idx[w]):
                    x[j] += Mw[i] * e
                du[w] += Mw[-1] * e
            d0, d1 = du
        us = []
        for gx, gd, (gl, gr) in zip(self._gx, self._gd, self._gr):
            u = gl.dot(r_left) + gr.dot(r_right) + gd[0] * d0 + gd[1] * d1
            for j, g in gx:
                u += g * x[j]
            us.append(float(u))
        if self._qp is not None:
            us = self._step_qp(x, d0, d1, r_left, r_right, us)
        um = self.umax
        ul, ur = us
        ul = saturate(ul, um, y_left, r_left)
        ur = saturate(ur, um, y_right, r_right)
        # Independent model driven by the applied inputs (Eq. 30); input observer: time update
        # x^_k+1|k = A x^_k|k + B (u_k + d_u,k|k).
        u = (ul, ur) if self.obs is None else (ul + d0, ur + d1)
        xn = []
        for arow, brow in zip(self._Arows, self._Bcols):
            v = 0.0
            for j, a in arow:
                v += a * x[j]
            for j, b in brow:
                v += b * u[j]
            xn.append(v)
        self._x = xn
        return ul, ur

    def _step_qp(self, x, d0, d1, r_left, r_right, u_unc):
        meas = self._meas
        n, p, na1 = self.n, self.p, self.preview
        meas[:n] = x
        meas[n] = d0
        meas[n + 1] = d1
        meas[n + p:n + p + na1] = r_left
        meas[n + p + na1:] = r_right
        np.dot(self._Gf, meas, out=self._f)
        np.dot(self._Fm, meas, out=self._off)
        if self._shift:
            uss = self._uss_rows @ meas
            np.subtract(self._t - uss, self._off, out=self._up)
            np.subtract(-self._t - uss, self._off, out=self._lo)
        else:
            np.subtract(self._t, self._off, out=self._up)
            np.subtract(-self._t, self._off, out=self._lo)
        c, ok = self._qp.solve(self._f, self._lo, self._up)
        if ok:
            # u = u_unc with the first moves replaced: u_unc - c_unc[:m] + c[:m] (KZ_c = [I 0 ...]).
            cu = self._mc0 @ meas
            u = [u_unc[i] - float(cu[i]) + float(c[i]) for i in range(self.m)]
            viol = max(abs(v) for v in u) - self.umax
            if viol > self.max_violation:
                self.max_violation = viol
            return u
        self.fallbacks += 1
        return u_unc
