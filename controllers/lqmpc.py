"""Dual-mode LQ-MPC (OMPC) with reference preview and the MCAS (Eqs. 25-47).

References
----------
Huynh, Verlinden, Vande Wouwer (2017), "Comparative Application of Model
Predictive Control Strategies to a Wheeled Mobile Robot", J. Intell. Robot.
Syst., section 6, Eqs. (25)-(47). J. A. Rossiter, "Model-Based Predictive
Control: A Practical Approach", CRC Press, 2003 (the paper's [7], [10]).
Scokaert, Rawlings (1996), IFAC World Congress. Gilbert, Tan (1991),
"Linear systems with state and control constraints: the theory and
application of maximal output admissible sets", IEEE TAC 36(9).

Formulation used here (and why)
-------------------------------
The paper's autonomous state (Eq. 41) carries the preview block
``R_k - L d_k`` whose shift matrix D_R (Eq. 39) keeps the last element
(``r_{k+n_a+1} = r_{k+n_a}``, Eq. 38): it has a unit eigenvalue, the cost
series of Eq. (43) does not converge in those coordinates and no Lyapunov
equation has a solution. Everything is therefore written in deviations from
the steady state of the *last previewed* reference r_inf = r_{k+n_a}::

    x~_k   = x_k - K_xr (r_inf - d_k)                        (state deviation)
    rho_k  = [r_{k+1} - r_inf, ..., r_{k+n_a-1} - r_inf]     (n_a - 1 entries;
                                                              r_{k+n_a} - r_inf = 0)
    Z_k    = [x~_k; c_k; rho_k]                              (Eq. 41, deviation form)

In these coordinates both shift blocks (c and rho) are nilpotent and Phi is
Schur, so the autonomous matrix Psi is Schur and the cost
``J = sum_j Z_j' W Z_j = Z_k' S Z_k`` follows from the discrete Lyapunov
equation ``Psi' S Psi - S + W = 0`` (Eqs. 43-44), solved exactly.

Stage cost (Eq. 29 in deviation variables, Eqs. 34-35): at each step j the
pair (x_{j+1}, u_j) is compared with the steady state of the target r_{j+1}
the input acts towards (Eq. 37 uses r_{k+1})::

    x_{j+1} - x_ss(r_{j+1}) = Phi x~_j + B c_j - Phi K_xr rho_j[0]
    u_j     - u_ss(r_{j+1}) = -K x~_j + c_j + K K_xr rho_j[0]

with Q = C' C on the first and R on the second.
"""
from __future__ import annotations

import functools
import math

import numpy as np
from scipy.linalg import solve_discrete_lyapunov
from scipy.optimize import linprog

from .base import Controller, saturate
from .errors import SolverError, TuningError, check_bool, check_int, check_real
from .gpc import HORIZON_MAX, HORIZON_WHY
from .models import DiscreteModel
from .qp import SOLVERS, DenseQP

__all__ = ["LQMPC", "LQMPC_DEFAULTS", "steady_state_map", "autonomous_model", "mcas", "lqmpc_design"]

#: Paper defaults (section 6.2) and the 12 V supply.
LQMPC_DEFAULTS = {"r": 0.045, "nc": 1, "na": 18, "constrained": False, "umax": 12.0, "solver": "daqp",
                  "delay_comp": False, "delay": 0.0}


def steady_state_map(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, float]:
    r"""Steady-state gains K_xr, K_ur of Eqs. (32)-(33): x_ss = K_xr (r - d), u_ss = K_ur (r - d).

    Solves :math:`\begin{bmatrix} C & 0 \\ A - I & B\end{bmatrix}
    \begin{bmatrix} x_{ss} \\ u_{ss}\end{bmatrix} = \begin{bmatrix} 1 \\ 0\end{bmatrix}` (Eq. 32).

    The plant has an integrator (a pole at z = 1). Then (A - I) is singular
    and the second block row forces B u_ss in the range of (A - I): for this
    plant the only solution is u_ss = 0 (a wheel held at any angle needs no
    voltage); K_ur is 0 by structure, and it is set to exactly 0 rather than
    left at rounding level. The system matrix of Eq. (32) itself is singular
    only if G has a *zero* at z = 1 (then r cannot be held); it is solved by
    least squares and a solution that does not satisfy Eq. (32) raises
    :class:`SolverError`. With C = [1, 0] (angle, speed) the result is
    K_xr = [1, 0]: the target state is "at the angle, at rest".
    """
    n = A.shape[0]
    M = np.block([[C, np.zeros((1, 1))], [A - np.eye(n), B]])
    rhs = np.concatenate([[1.0], np.zeros(n)])
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    if np.linalg.norm(M @ sol - rhs) > 1e-8:
        raise SolverError("steady state (Eq. 32): the model cannot hold a constant output (zero at z = 1)")
    Kxr, Kur = sol[:n], float(sol[n])
    if abs(np.linalg.det(A - np.eye(n))) < 1e-12 * max(1.0, np.linalg.norm(A) ** n):
        # Integrating plant: u_ss = 0 exactly; K_xr from C x = 1, (A - I) x = 0.
        Kur = 0.0
        Kxr, *_ = np.linalg.lstsq(np.vstack([C, A - np.eye(n)]), rhs, rcond=None)
    return Kxr.reshape(n), Kur


def autonomous_model(A, B, C, K, Kxr, Kur, nc: int, na: int):
    """Autonomous model Psi, input row K_Z and stage-cost rows (Eqs. 39-42, deviation form).

    Returns
    -------
    Psi : ndarray (nz, nz)
    KZ : ndarray (nz,)
        u_k - u_ss(r_inf) = KZ @ Z_k (Eq. 42).
    Gx : ndarray (n, nz), Gu : ndarray (nz,)
        Rows of the stage-cost terms x_{k+1} - x_ss(r_{k+1}) and u_k - u_ss(r_{k+1}).
    """
    n = A.shape[0]
    nr = max(na - 1, 0)
    nz = n + nc + nr
    B = B.reshape(n)
    K = K.reshape(n)
    Phi = A - np.outer(B, K)                                               # Phi = A - B K
    Psi = np.zeros((nz, nz))
    Psi[:n, :n] = Phi
    Psi[:n, n] = B                                                         # Eq. (36): + B c_k
    if nr:
        Psi[:n, n + nc] = (np.eye(n) - Phi) @ Kxr                          # Eq. (36): (I - Phi) K_xr r_{k+1}
        Psi[n + nc:, n + nc:] = np.eye(nr, k=1)                            # Eq. (39): D_R (nilpotent here)
    Psi[n:n + nc, n:n + nc] = np.eye(nc, k=1)                              # c shift, c_{k+nc} = 0 (Eq. 28)
    KZ = np.zeros(nz)
    KZ[:n] = -K                                                            # Eq. (42)
    KZ[n] = 1.0
    Gx = np.zeros((n, nz))
    Gx[:, :n] = Phi
    Gx[:, n] = B
    Gu = np.zeros(nz)
    Gu[:n] = -K
    Gu[n] = 1.0
    if nr:
        KZ[n + nc] = float(K @ Kxr) + Kur                                  # Eq. (37): (K K_xr + K_ur)
        Gx[:, n + nc] = -Phi @ Kxr
        Gu[n + nc] = float(K @ Kxr)
    return Psi, KZ, Gx, Gu


@functools.lru_cache(maxsize=32)
def _mcas_cached(key: tuple, nz: int, umax: float, max_steps: int, tol: float):
    Psi = np.array(key[0]).reshape(nz, nz)
    KZ = np.array(key[1])
    return _mcas(Psi, KZ, umax, max_steps, tol)


def mcas(Psi: np.ndarray, KZ: np.ndarray, umax: float, max_steps: int = 2000, tol: float = 1e-9) -> dict:
    r"""Maximal controlled admissible set of ``Z+ = Psi Z`` for ``|K_Z Z| <= umax`` (Gilbert & Tan 1991).

    The set :math:`O_\infty = \{Z : |K_Z \Psi^j Z| \le u_{max}\ \forall j \ge 0\}`
    is built row by row: the rows for j + 1 are added until an LP shows they
    are implied by the rows 0..j (then :math:`O_{j+1} = O_j = O_\infty`,
    Gilbert-Tan's finite determination, valid since Psi is Schur). The rows
    that are then redundant (implied by the others) are removed one by one,
    each by an LP (``scipy.optimize.linprog``, HiGHS). The set is symmetric,
    so rows come in +- pairs and are tested as pairs.

    Results are cached by the exact (Psi, K_Z, umax), so a sweep that builds
    many controllers with one tuning computes it once.

    Returns
    -------
    dict
        ``F`` (rows, nz): the constraint matrix of Eq. (47), ``F Z <= t``;
        ``t`` (rows,); ``steps`` (prediction steps j* Gilbert-Tan needed);
        ``rows_before`` (rows before redundancy removal); ``j`` (the
        prediction step of each kept +- pair).
    """
    key = (tuple(np.asarray(Psi, float).ravel().tolist()), tuple(np.asarray(KZ, float).ravel().tolist()))
    return _mcas_cached(key, int(Psi.shape[0]), float(umax), int(max_steps), float(tol))


def _lp_max(c: np.ndarray, A: np.ndarray, b: np.ndarray) -> float:
    """max c'Z s.t. A Z <= b (Z free, b > 0 so Z = 0 is feasible); +inf if unbounded.

    HiGHS' presolve reported some of these (feasible, unbounded) LPs as
    infeasible; presolve is off, and a residual "infeasible" status - impossible
    since Z = 0 is feasible - is read as unbounded, the conservative answer
    (the row is kept).
    """
    res = linprog(-c, A_ub=A, b_ub=b, bounds=[(None, None)] * len(c), method="highs",
                  options={"presolve": False})
    if res.status in (2, 3):
        return math.inf
    if res.status != 0:
        raise SolverError(f"MCAS: linprog failed (status {res.status}: {res.message})")
    return -res.fun


def _mcas(Psi, KZ, umax, max_steps, tol):
    rows = [KZ.copy()]                          # h_j = K_Z Psi^j
    h = KZ.copy()
    steps = None
    for j in range(1, max_steps + 1):
        h = h @ Psi
        Hs = np.array(rows)
        A = np.vstack([Hs, -Hs])
        b = umax * np.ones(A.shape[0])
        if _lp_max(h, A, b) <= umax * (1 + tol):   # symmetric set: max <= umax <=> min >= -umax
            steps = j
            break
        rows.append(h.copy())
    if steps is None:
        raise SolverError(f"MCAS: Gilbert-Tan did not terminate within {max_steps} prediction steps")
    rows_before = 2 * len(rows)
    keep = list(range(len(rows)))
    Hs = np.array(rows)
    for i in reversed(range(len(rows))):
        others = [k for k in keep if k != i]
        if not others:
            continue
        Ho = Hs[others]
        A = np.vstack([Ho, -Ho])
        b = umax * np.ones(A.shape[0])
        if _lp_max(Hs[i], A, b) <= umax * (1 + tol):
            keep = others
    keep.sort()
    Hk = Hs[keep]
    F = np.vstack([Hk, -Hk])                                               # Eq. (47): F = [M N V]
    t = umax * np.ones(F.shape[0])
    return {"F": F, "t": t, "steps": steps, "rows_before": rows_before, "j": np.array(keep)}


@functools.lru_cache(maxsize=64)
def _design_cached(key, n, r, nc, na):
    A = np.array(key[0]).reshape(n, n)
    B = np.array(key[1]).reshape(n, 1)
    C = np.array(key[2]).reshape(1, n)
    return _design(A, B, C, r, nc, na)


def lqmpc_design(model: DiscreteModel, r: float, nc: int, na: int) -> dict:
    """Offline LQ-MPC matrices: K (dlqr), K_xr, K_ur, Psi, K_Z, S and the gains of Eq. (45) (cached)."""
    A, B, C = (np.asarray(v, float) for v in (model.A, model.B, model.C))
    key = (tuple(A.ravel().tolist()), tuple(B.ravel().tolist()), tuple(C.ravel().tolist()))
    return _design_cached(key, A.shape[0], float(r), int(nc), int(na))


def _design(A, B, C, r, nc, na):
    import control as ct   # lazily: python-control takes ~1 s to import
    n = A.shape[0]
    Q = C.T @ C                                                            # Q = C' C (section 6.2)
    K, P, _ = ct.dlqr(A, B, Q, np.array([[r]]))                            # LQR: u = -K x (Eq. 27)
    K = np.asarray(K, float).reshape(n)
    Kxr, Kur = steady_state_map(A, B, C)                                   # Eqs. (32)-(33)
    Psi, KZ, Gx, Gu = autonomous_model(A, B, C, K, Kxr, Kur, nc, na)      # Eqs. (39)-(42)
    W = Gx.T @ Q @ Gx + r * np.outer(Gu, Gu)
    S = solve_discrete_lyapunov(Psi.T, W)                                  # Eqs. (43)-(44): Psi'S Psi - S + W = 0
    S = 0.5 * (S + S.T)
    ic = slice(n, n + nc)
    Sc = S[ic, ic]
    Sxc = S[:n, ic]
    Scr = S[ic, n + nc:]
    # Eq. (45): c = -Sc^-1 (Scr rho + Sxc' x~)
    Lx = -np.linalg.solve(Sc, Sxc.T)
    Lr = -np.linalg.solve(Sc, Scr)
    return {"K": K, "P": np.asarray(P), "Kxr": Kxr, "Kur": Kur, "Psi": Psi, "KZ": KZ, "S": S,
            "Sc": Sc, "Sxc": Sxc, "Scr": Scr, "Lx": Lx, "Lr": Lr, "W": W}


#: Largest control horizon n_c [samples] of the SISO law: building the MCAS for n_c = 100 takes about 2 s
#: here (n_c = 200: 11 s) and the paper's largest is 40.
NC_MAX = 100
#: Largest preview n_a [samples]: the GPC's horizon bound (5 s at 100 Hz), one limit for both laws.
NA_MAX = HORIZON_MAX


def set_lq_tuning(ctrl, r, nc, na, constrained, umax, solver, nc_max: int = NC_MAX) -> None:
    """Check and set the tuning shared by :class:`LQMPC` and the coupled law (TuningError on bad input).

    Sets ``r`` (R > 0), ``nc`` (>= 1), ``na`` (>= 0), ``constrained``, ``umax`` (> 0 V),
    ``solver``, ``preview = na + 1`` and zeroes ``fallbacks`` and ``max_violation``.
    """
    ctrl.r = check_real("r", r, lo=0.0, lo_open=True)
    ctrl.nc = check_int("nc", nc, lo=1, hi=nc_max, what=f"at most {nc_max}: the offline design grows fast "
                                                       f"with n_c; the paper's largest is 40")
    ctrl.na = check_int("na", na, lo=0, hi=NA_MAX, what=HORIZON_WHY)
    ctrl.constrained = check_bool("constrained", constrained)
    ctrl.umax = check_real("umax", umax, lo=0.0, lo_open=True, unit="V")
    if solver not in SOLVERS:
        raise TuningError(f"solver: expected one of {SOLVERS}, got {solver!r}")
    ctrl.solver = solver
    ctrl.preview = ctrl.na + 1
    ctrl.fallbacks = 0
    ctrl.max_violation = 0.0


class LQMPC(Controller):
    r"""Dual-mode LQ-MPC of the paper with n_a-sample reference preview (Eqs. 25-47).

    Mode 1 (k <= n_c): :math:`u = -K \tilde x + c` with n_c free moves c;
    mode 2: the LQR :math:`u = -K \tilde x` (Eqs. 27-28, 34-35). The moves
    minimise the infinite-horizon cost :math:`J = Z_k^T S Z_k` (Eqs. 29, 43-44);
    unconstrained (Eq. 45): :math:`c_k = -S_c^{-1}(S_{cr}\rho_k + S_{xc}^T \tilde x_k)`
    and (Eq. 46) :math:`u_k = u_{ss} + K_Z Z_k`.

    Observer (Eqs. 30-31): an independent model :math:`\hat x_{k+1} = A \hat x_k + B u_k`
    driven by the applied input gives the output disturbance
    :math:`d_k = y_k - C \hat x_k`, constant over the prediction; targets are
    :math:`x_{ss} = K_{xr}(r - d_k)`. (For an integrating plant an output
    disturbance cannot be estimated jointly with the angle state by a
    Luenberger observer: the pair is unobservable. The independent model is
    Rossiter's standard choice and gives offset-free tracking.)

    Modes (``constrained``):

    - ``False`` (default): **saturation only** - the unconstrained law clipped
      to +-umax, as the paper ran it on the real robot (section 6.3).
    - ``True``: a QP over the n_c moves subject to the maximal controlled
      admissible set :math:`F Z_k \le t` (Eq. 47, Gilbert-Tan, computed
      offline and cached).

    Fallback: when the QP is infeasible (the state is outside the MCAS, e.g.
    a large step with few moves) or not solved, the saturated unconstrained
    law is applied and ``fallbacks`` is incremented. The output is always
    finite and within +-umax.

    Parameters
    ----------
    model : DiscreteModel, optional
        Design model (default: Eq. 5 discretised at 0.01 s).
    r : float
        Input weight R > 0 (Q = C^T C).
    nc : int
        Number of degrees of freedom n_c >= 1.
    na : int
        Feedforward horizon n_a >= 0; ``preview = na + 1``.
    constrained : bool
        See the modes above.
    umax : float
        Input bound [V] (> 0).
    solver : {"daqp", "osqp"}
        QP back-end.
    """

    #: The paper's tuning (section 6.2), the one home of LQ-MPC's defaults.
    DEFAULTS = LQMPC_DEFAULTS
    PARAM_KINDS = {"r": "real", "nc": "int", "na": "int", "umax": "real", "constrained": "bool", "solver": "solver",
                   "delay_comp": "bool", "delay": "real"}

    def __init__(self, model: DiscreteModel | None = None, r: float = LQMPC_DEFAULTS["r"],
                 nc: int = LQMPC_DEFAULTS["nc"], na: int = LQMPC_DEFAULTS["na"],
                 constrained: bool = LQMPC_DEFAULTS["constrained"], umax: float = LQMPC_DEFAULTS["umax"],
                 solver: str = LQMPC_DEFAULTS["solver"], delay_comp: bool = LQMPC_DEFAULTS["delay_comp"],
                 delay: float = LQMPC_DEFAULTS["delay"]):
        self._use_model(model)
        self._use_delay(delay_comp, delay)
        set_lq_tuning(self, r, nc, na, constrained, umax, solver)

        A, B, C = (np.asarray(v, float) for v in (self.model.A, self.model.B, self.model.C))
        self._B, self._C = B.reshape(-1), C.reshape(-1)
        n = A.shape[0]
        self.n = n
        self.design = d = lqmpc_design(self.model, self.r, self.nc, self.na)
        self.K, self.Kxr, self.Kur = d["K"], d["Kxr"], d["Kur"]
        nr = max(self.na - 1, 0)
        self.nr = nr
        # Measurement vector m = [x^ (n), d (1), r_preview (na+1)] -> free part of Z = [x~; rho].
        nm = n + 1 + self.preview
        Mx = np.zeros((n, nm))
        Mx[:, :n] = np.eye(n)
        Mx[:, n] = self.Kxr                      # x~ = x^ - Kxr (r_inf - d)
        Mx[:, -1] -= self.Kxr
        Mr = np.zeros((nr, nm))
        for i in range(nr):                      # rho_i = r_{k+1+i} - r_inf, preview index 1+i
            Mr[i, n + 1 + 1 + i] = 1.0
            Mr[i, -1] -= 1.0
        Mc = d["Lx"] @ Mx + d["Lr"] @ Mr         # Eq. (45): c = Mc @ m
        self._mc0 = Mc[0].copy()
        KZ = d["KZ"]
        Mfree = np.vstack([Mx, Mr])              # [x~; rho] = Mfree @ m
        KZfree = np.concatenate([KZ[:n], KZ[n + self.nc:]])
        Mu_ss = np.zeros(nm)                     # u_ss = Kur (r_inf - d)
        Mu_ss[-1] = self.Kur
        Mu_ss[n] = -self.Kur
        # Eq. (46): u = u_ss + KZ Z with c = Mc m.
        self._g_unc = Mu_ss + KZfree @ Mfree + KZ[n:n + self.nc] @ Mc
        self._g_x = self._g_unc[:n].copy()
        self._g_d = float(self._g_unc[n])
        self._g_r = self._g_unc[n + 1:].copy()
        self._Ad = A.copy()
        self._m = np.zeros(nm)
        self.mcas = None
        self._qp = None
        if self.constrained:
            self.mcas = mc = mcas(d["Psi"], KZ, self.umax)
            F = mc["F"]
            Fc = F[:, n:n + self.nc]
            Ffree = np.hstack([F[:, :n], F[:, n + self.nc:]])
            # QP in c: min 0.5 c'(2 Sc) c + (2 (Sxc' x~ + Scr rho))' c  s.t.  Fc c <= t - Ffree Zfree
            # The kept rows come in +- pairs (symmetric set): use each pair as one two-sided row.
            half = F.shape[0] // 2
            self._Fc = np.ascontiguousarray(Fc[:half])
            self._Fm = np.ascontiguousarray(Ffree[:half] @ Mfree)   # row value offset from m
            self._Gf = 2.0 * (np.hstack([d["Sxc"].T, d["Scr"]]) @ Mfree)
            self._qp = DenseQP(2.0 * d["Sc"], self._Fc, simple_bounds=False, solver=solver)
            self._t = mc["t"][:half].copy()
            self._lo = np.empty(half)
            self._up = np.empty(half)
            self._f = np.empty(self.nc)
            self._off = np.empty(half)
            # u_ss shifts the bounds of u (0 for an integrating plant).
            self._uss_row = Mu_ss
        self.reset()

    @property
    def params(self) -> dict:
        p = {"r": self.r, "nc": self.nc, "na": self.na, "constrained": self.constrained,
             "umax": self.umax, "solver": self.solver, "ts": self.ts,
             "mcas_rows": None if self.mcas is None else int(self.mcas["F"].shape[0])}
        if self.delay_comp:
            p.update(delay_comp=True, delay=self.delay)
        return p

    def reset(self, y0: float = 0.0, u0: float = 0.0) -> None:
        """Rest at ``y0``: the model state is the steady state at y0 (x^ = K_xr y0), d = 0."""
        self._x = [float(v) for v in self.Kxr * float(y0)]
        self.fallbacks = 0
        self.max_violation = 0.0

    def step(self, y: float, r_preview) -> float:
        x = self._x
        C = self._C
        d = float(y) - sum(c * v for c, v in zip(C, x))                     # Eq. (31): d_k = y_k - C x^_k
        um = self.umax
        u_unc = float(self._g_r.dot(r_preview)) + self._g_d * d
        for g, v in zip(self._g_x, x):
            u_unc += g * v
        if self._qp is None:
            u = u_unc
        else:
            u = self._step_qp(x, d, r_preview, u_unc)
        u = saturate(u, um, y, r_preview)
        # Independent model driven by the applied input (Eq. 30).
        A, B = self._Ad, self._B
        n = self.n
        self._x = [sum(A[i, j] * x[j] for j in range(n)) + B[i] * u for i in range(n)]
        return u

    def _step_qp(self, x, d, r_preview, u_unc):
        m = self._m
        n = self.n
        m[:n] = x
        m[n] = d
        m[n + 1:] = r_preview
        np.dot(self._Gf, m, out=self._f)
        np.dot(self._Fm, m, out=self._off)
        uss = float(self._uss_row @ m) if self.Kur != 0.0 else 0.0
        np.subtract(self._t - uss, self._off, out=self._up)
        np.subtract(-self._t - uss, self._off, out=self._lo)
        c, ok = self._qp.solve(self._f, self._lo, self._up)
        if ok:
            # u = u_ss + KZ Z = (u_unc with c replaced): u_unc - KZ_c c_unc + KZ_c c, KZ_c = e1.
            c_unc0 = float(self._mc0.dot(m))
            u = u_unc - c_unc0 + float(c[0])
            viol = abs(u) - self.umax
            if viol > self.max_violation:
                self.max_violation = viol
            return u
        self.fallbacks += 1
        return u_unc
