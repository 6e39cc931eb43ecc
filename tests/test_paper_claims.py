"""The paper's claims and the loop's documented laws that no other test checked, each against a reference from
outside the code under test: the paper's own figure, an independent numerical solution, or values derived by hand
here from the code's documented law.

- Conclusion and abstract: "MPC allows the reduction of the actuator energy consumption up to 70 %".
- Section 6.2: the LQ-MPC with n_c = 1, n_a = 18, R = 0.045 (Q = C'C) against the exact optimum of the same
  LQ problem, solved here by dense least squares over a long horizon.
- Section 3.2 and wmr_sim/loop.py: the friction feedforward of 0.66 V signed by the wheel's direction of
  rotation (so it opposes the voltage when the controller brakes), at rest by the sign of the controller's
  voltage, ramped linearly over the smallest 0.02 V.
- wmr_sim/pose.py, Kanayama et al. (1990), Eq. 9: the k_x and k_psi terms of the tracking law, one gain at a time.

References: Huynh, Verlinden, Vande Wouwer (2017), J. Intell. Robot. Syst., abstract, sections 3.2, 6, 7, 8,
Table 4; Kanayama, Kimura, Miyazaki, Noguchi, "A stable tracking control method for an autonomous mobile
robot", IEEE ICRA 1990.
"""
from __future__ import annotations

import contextlib
import math
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import COUNT_RAD, ConstantVoltage

# Paper, Eq. (5) and section 6.2: the design model and the LQ-MPC's tuning; Ts = 0.01 s (100 Hz).
K_EQ5, TAU_EQ5, TS = 1.715, 0.09, 0.01
R_LQ, NA_LQ = 0.045, 18
#: Paper, abstract and conclusion (section 8): MPC reduces the actuator's energy consumption "up to 70 %".
ENERGY_CLAIM_PCT = 70.0


# ----------------------------------------------------------------------------- "up to 70 % less energy"
@pytest.fixture(scope="module")
def tables():
    from experiments.table4 import table4
    return {"linear": table4("linear"), "mujoco": table4("mujoco")}


def test_mpc_energy_reduction_is_the_papers_up_to_70_percent(tables):
    """The paper's "up to 70 %" (abstract; conclusion, section 8) set against the code's Table 4 runs (the 1 rad
    step, the paper's tunings), energy of each MPC law against the PID's, 100 (1 - E_MPC / E_PID):

    - electrical energy at the motor terminals, integral of U i dt (MuJoCo robot; the physical "actuator energy
      consumption"): GPC 44.6 %, LQ-MPC 74.2 %: the best law's reduction is the paper's 70 % (+4.2 points;
      band +-8 points);
    - input energy, integral of u^2 dt of the controller output (the measure of the paper's Matlab comparison):
      GPC 79.8 %, LQ-MPC 82.9 % on the linear model, 74.0 % and 81.7 % on MuJoCo: every law reaches the 70 %,
      and exceeds it by 4 to 13 points (the paper's own maximum-input benefits, Table 4, are 74 % and 80 %).

    LQ-MPC saves more than GPC on every measure, as the paper finds (section 7: "the LQMPC algorithm required a
    smaller input ... leading to less energy consumption")."""
    mj, lin = tables["mujoco"]["rows"], tables["linear"]["rows"]
    elec = {n: mj[n]["electrical_energy_benefit_pct"] for n in ("gpc", "lqmpc")}
    assert all(v > 0 for v in elec.values()), elec
    assert max(elec.values()) == pytest.approx(ENERGY_CLAIM_PCT, abs=8.0), elec
    for rows in (lin, mj):
        u2 = {n: rows[n]["input_energy_benefit_pct"] for n in ("gpc", "lqmpc")}
        assert all(v >= ENERGY_CLAIM_PCT for v in u2.values()), u2
        assert u2["lqmpc"] > u2["gpc"]
    assert elec["lqmpc"] > elec["gpc"]
    # The benefit is the ratio it says it is (the PID is the reference, paper section 7).
    for n in ("gpc", "lqmpc"):
        assert elec[n] == pytest.approx(100 * (1 - mj[n]["electrical_energy_j"] / mj["pid"]["electrical_energy_j"]))


# ----------------------------------------------------------------------------- LQ-MPC against the exact optimum
def _eq5_zoh():
    """Eq. (5) discretised by hand with a zero-order hold at Ts: state (angle, speed), g = 1 - exp(-Ts / tau):
    A = [[1, tau g], [0, 1 - g]], B = [K (Ts - tau g), K g], C = [1, 0]."""
    g = -math.expm1(-TS / TAU_EQ5)
    A = np.array([[1.0, TAU_EQ5 * g], [0.0, 1.0 - g]])
    B = np.array([K_EQ5 * (TS - TAU_EQ5 * g), K_EQ5 * g])
    return A, B


def _dense_lq(N: int = 400):
    """The finite-horizon LQ problem over N free moves, as dense least squares (numpy only, no Riccati equation):

        min_u  sum_{i=1}^{N} (C x_i + d - r_i)^2 + R sum_{i=0}^{N-1} u_i^2,   x_{i+1} = A x_i + B u_i,

    r_i the preview held beyond n_a samples (Eq. 38), d the output disturbance (Eqs. 30-31). The output
    y_i = C A^i x_0 + sum_{j<i} C A^{i-1-j} B u_j is affine in u, so the optimum solves
    [G; sqrt(R) I] u = [r - d - Phi x_0; 0] in the least-squares sense. Returns the first row of the solution map:
    u_0 = m @ (r - d - Phi x_0), and Phi."""
    A, B = _eq5_zoh()
    Phi = np.zeros((N, 2))
    G = np.zeros((N, N))
    Ai = np.eye(2)
    h = np.zeros(N)                                   # h[m] = C A^m B
    AmB = B.copy()
    for m in range(N):
        h[m] = AmB[0]
        AmB = A @ AmB
    for i in range(N):
        Ai = A @ Ai
        Phi[i] = Ai[0]
        G[i, :i + 1] = h[i::-1]
    M = np.vstack([G, math.sqrt(R_LQ) * np.eye(N)])
    first = np.linalg.pinv(M)[0, :N]                  # the zero rows of the right-hand side drop out
    return first, Phi


def _optimal_first_move(first, Phi, x0, d, rprev):
    N = len(first)
    r = np.array([rprev[min(i, len(rprev) - 1)] for i in range(1, N + 1)])
    return float(first @ (r - d - Phi @ np.asarray(x0, float)))


def test_papers_lqmpc_first_move_is_the_exact_lq_optimum():
    """The paper's LQ-MPC (n_c = 1, n_a = 18, R = 0.045, Q = C'C; the code's defaults) against the optimum of the
    same LQ problem solved here by dense least squares (above): 400 free moves, which is the infinite horizon to
    rounding (the first move of 300 moves agrees to 1e-13 V). With K the LQR gain, n_c = 1 is not an approximation:
    the first move is the optimum (test_lqmpc.test_nc1_first_move_equals_nc18). Checked from rest on the paper's
    step preview, at every sample of the closed-loop 1 rad step on the linear plant (where the controller's
    model state is the plant's), and on random states, disturbances and previews. Measured: 4e-14 V from rest and
    along the closed loop, 6.6e-13 V on the random states (which ask for up to 52 V); tolerance 1e-11 V."""
    from controllers import LQMPC
    from wmr_sim.loop import run_closed_loop
    from wmr_sim.plants import LinearPlant
    first, Phi = _dense_lq(400)
    first300, Phi300 = _dense_lq(300)
    c = LQMPC()
    assert (c.r, c.nc, c.na) == (R_LQ, 1, NA_LQ)
    A, B = _eq5_zoh()
    np.testing.assert_allclose(c.model.A, A, rtol=1e-12, atol=1e-15)        # the same design model (Eq. 5)
    np.testing.assert_allclose(np.ravel(c.model.B), B, rtol=1e-12)
    # From rest, the step 10 samples ahead in the preview.
    rprev = np.r_[np.zeros(10), np.ones(9)]
    c.reset()
    u = c.step(0.0, rprev)
    ref = _optimal_first_move(first, Phi, [0.0, 0.0], 0.0, rprev)
    assert ref == pytest.approx(_optimal_first_move(first300, Phi300, [0.0, 0.0], 0.0, rprev), abs=1e-12)
    assert u == pytest.approx(ref, abs=1e-11)
    # Every sample of the closed loop (no saturation: max |u| 2.33 V).
    n = 401
    r = np.where(np.arange(n) * TS >= 1.0 - 1e-9, 1.0, 0.0)
    tr = run_closed_loop(LinearPlant(), [LQMPC(), LQMPC()], r)
    assert np.max(np.abs(tr.u)) < 12.0
    r_ext = np.r_[r, np.full(NA_LQ, r[-1])]
    refs = [_optimal_first_move(first, Phi, [tr.theta[k, 0], tr.omega[k, 0]], 0.0, r_ext[k:k + NA_LQ + 1])
            for k in range(n)]
    np.testing.assert_allclose(tr.u[:, 0], refs, rtol=0, atol=1e-11)
    # Random model states, output disturbances d = y - C x^ and previews (the same law with its 12 V saturation
    # moved out of the way: these states ask for up to 52 V).
    wide = LQMPC(umax=1e6)
    rng = np.random.default_rng(17)
    for _ in range(20):
        x0 = rng.standard_normal(2) * [1.0, 5.0]
        d = 0.3 * rng.standard_normal()
        rp = np.cumsum(rng.standard_normal(NA_LQ + 1))
        wide.reset()
        wide._x = [float(v) for v in x0]
        assert wide.step(x0[0] + d, rp) == pytest.approx(_optimal_first_move(first, Phi, x0, d, rp), abs=1e-11)


# ----------------------------------------------------------------------------- friction feedforward
class _ScriptedPlant:
    """A plant that reports the wheel speeds it is given (one row per sample) and records the voltages applied:
    the feedforward's inputs and output, nothing else. One odometer count of wheel angle is the paper's
    (conftest.COUNT_RAD), the feedforward the paper's 0.66 V, the supply 12 V."""

    name = "scripted"
    timestep = TS
    u_max = 12.0
    default_friction_ff = 0.66
    count_rad = COUNT_RAD
    has_current = False
    body_names = ()

    def __init__(self, omega):
        self.omega = np.asarray(omega, dtype=float)
        self.applied = []

    def session(self):
        return contextlib.nullcontext()

    def reset(self):
        self.applied.clear()

    def set_voltage(self, left, right):
        self.applied.append((left, right))

    def advance(self, nstep):
        pass

    def sample(self, out, k):
        out.omega[k] = self.omega[k]


class _Scripted(ConstantVoltage):
    """The controller's voltages, one per sample."""

    def __init__(self, us):
        super().__init__(0.0)
        self.us, self.k = list(us), 0

    def reset(self, y0=0.0, u0=0.0):
        self.k = 0

    def step(self, y, r):
        self.k += 1
        return self.us[self.k - 1]


#: (wheel speed [rad/s], controller voltage [V], terminal voltage [V]) by hand from wmr_sim/loop.py's law: the
#: wheel is at rest below one odometer count per control period, 1.64e-3 rad / 0.01 s = 0.164 rad/s; moving, the
#: feedforward is +-0.66 V by the direction of rotation whatever the controller asks; at rest it follows the sign
#: of the controller's voltage, ramped as 0.66 u / 0.02 for |u| < 0.02 V; the sum is limited to +-12 V.
FEEDFORWARD_CASES = [
    (5.0, 3.0, 3.66),          # driving forward
    (-5.0, -3.0, -3.66),       # driving backward
    (5.0, -3.0, -2.34),        # braking while rolling forward: the feedforward opposes the controller
    (-5.0, 3.0, 2.34),         # braking while rolling backward
    (5.0, -12.0, -11.34),      # full braking: 12 V asked, 11.34 V applied
    (-5.0, 12.0, 11.34),
    (0.17, -1.0, -0.34),       # just above the rest speed: still by the rotation
    (-0.17, 1.0, 0.34),
    (0.16, -1.0, -1.66),       # just below: at rest, by the controller's sign
    (-0.16, 1.0, 1.66),
    (0.0, 1.0, 1.66),
    (0.0, -1.0, -1.66),
    (0.0, 0.02, 0.68),         # the ramp's ends
    (0.0, -0.02, -0.68),
    (0.0, 0.01, 0.34),         # on the ramp: 0.01 + 0.66 * 0.5
    (0.0, -0.005, -0.17),      # -0.005 - 0.66 * 0.25
    (0.1, 0.019, 0.646),       # 0.019 + 0.66 * 0.95
    (0.0, 0.0, 0.0),           # at rest with nothing asked: nothing applied
    (0.0, 11.5, 12.0),         # limited to the supply
    (0.0, -11.5, -12.0),
]


def test_friction_feedforward_sign_when_braking_and_ramp_at_rest():
    from wmr_sim.loop import run_closed_loop
    w, u, expected = (np.array(col, dtype=float) for col in zip(*FEEDFORWARD_CASES))
    # The right wheel sees the mirror image: the law is odd in (w, u).
    plant = _ScriptedPlant(np.column_stack([w, -w]))
    tr = run_closed_loop(plant, [_Scripted(u), _Scripted(-u)], np.zeros(len(u)))
    np.testing.assert_allclose(tr.voltage[:, 0], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.voltage[:, 1], -expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(tr.u[:, 0], u)                       # the controller's output is recorded as is
    assert [a for a, _ in plant.applied] == list(tr.voltage[:, 0])     # and the plant got the terminal voltage
    assert tr.meta["friction_ff"] == 0.66
    # friction_ff = 0 switches it off: the controller's voltage only, limited.
    tr0 = run_closed_loop(_ScriptedPlant(np.column_stack([w, -w])), [_Scripted(u), _Scripted(-u)],
                          np.zeros(len(u)), friction_ff=0.0)
    np.testing.assert_allclose(tr0.voltage[:, 0], np.clip(u, -12, 12), rtol=0, atol=0)


def test_friction_feedforward_while_the_robot_brakes_on_mujoco():
    """On the MuJoCo robot: 4 V forward for 0.5 s, then -2 V. While the wheel still rolls forward (above one count
    per sample) the terminal voltage is -2 + 0.66 = -1.34 V, once it turns backward -2.66 V; at no sample does
    the sign of the feedforward differ from that of the wheel's rotation when it moves."""
    from wmr_sim.loop import run_closed_loop
    from wmr_sim.plants import MujocoPlant

    us = [4.0] * 50 + [-2.0] * 100
    tr = run_closed_loop(MujocoPlant(), [_Scripted(us), _Scripted(us)], np.zeros(len(us)))
    w, v, u = tr.omega[:, 0], tr.voltage[:, 0], tr.u[:, 0]
    rest = COUNT_RAD / TS
    braking = (u < 0) & (w > rest)
    backward = (u < 0) & (w < -rest)
    assert braking.sum() >= 3 and backward.sum() >= 10, (braking.sum(), backward.sum())
    np.testing.assert_allclose(v[braking], -1.34, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v[backward], -2.66, rtol=0, atol=1e-12)
    moving = np.abs(w) > rest
    np.testing.assert_array_equal(np.sign(v[moving] - u[moving]), np.sign(w[moving]))


# ----------------------------------------------------------------------------- Kanayama's k_x and k_psi
def _one_sample_of_the_law(gains, robot, ref, v_r=0.2, w_r=0.0):
    """Offsets [rad] of the wheel set points the pose loop accumulates from one sample's error: the robot's pose
    and the plan's, both (x, y, psi) relative to the start pose (0, 0, 0), truth mode, r = 0.05 m, b = 0.22 m."""
    from wmr_sim.pose import PoseFeedback
    plan = SimpleNamespace(t=np.zeros(2), pose=np.array([[0.0, 0.0, 0.0], ref]), v=np.full(2, v_r),
                           omega=np.full(2, w_r))
    pf = PoseFeedback(plan, "truth", wheel_radius=0.05, track_width=0.22, odometer_track=0.22, gains=gains)
    out = SimpleNamespace(pose=np.array([[0.0, 0.0, 0.0], robot], dtype=float), y=np.zeros((2, 2)))
    assert pf(0, out) == (0.0, 0.0)
    assert pf(1, out) == (0.0, 0.0)          # an error at sample 1 moves the set points from sample 2 on
    return pf.dl, pf.dr


#: By hand, with Ts / r = 0.01 / 0.05 = 0.2 rad per (m/s) of rim-speed change and b / 2 = 0.11 m:
#: delta_l,r = 0.2 [(v - v_r) -+ (omega - omega_r) 0.11], v = v_r cos e_psi + k_x e_x,
#: omega = omega_r + v_r (k_y e_y + k_psi sin e_psi), e_x, e_y the error in the robot's frame.
def test_kanayama_k_x_term_alone():
    only_kx = {"k_x": 5.0, "k_y": 0.0, "k_psi": 0.0}
    # The reference 2 cm ahead: e_x = 0.02 m, so v - v_r = 5 * 0.02 = 0.1 m/s on both rims: 0.2 * 0.1 = 0.02 rad.
    dl, dr = _one_sample_of_the_law(only_kx, robot=(0.0, 0.0, 0.0), ref=(0.02, 0.0, 0.0))
    assert dl == pytest.approx(0.02, rel=1e-12) and dr == pytest.approx(0.02, rel=1e-12)
    # The same 2 cm along a heading of 0.3 rad (robot and plan both at 0.3 rad): e_x is the error projected on the
    # robot's heading, cos(0.3) 0.02 cos(0.3) + sin(0.3) 0.02 sin(0.3) = 0.02 m again.
    a = 0.3
    dl, dr = _one_sample_of_the_law(only_kx, robot=(0.0, 0.0, a), ref=(0.02 * math.cos(a), 0.02 * math.sin(a), a))
    assert dl == pytest.approx(0.02, rel=1e-12) and dr == pytest.approx(0.02, rel=1e-12)
    # 2 cm to the side instead (e_x = 0, e_y = 0.02 m): with k_y = 0 nothing at all.
    dl, dr = _one_sample_of_the_law(only_kx, robot=(0.0, 0.0, 0.0), ref=(0.0, 0.02, 0.0))
    assert (dl, dr) == pytest.approx((0.0, 0.0), abs=1e-15)
    # Behind the robot (e_x = -0.03 m): it slows down, -0.2 * 5 * 0.03 = -0.03 rad.
    dl, dr = _one_sample_of_the_law(only_kx, robot=(0.03, 0.0, 0.0), ref=(0.0, 0.0, 0.0))
    assert dl == pytest.approx(-0.03, rel=1e-12) and dr == pytest.approx(-0.03, rel=1e-12)


def test_kanayama_k_psi_term_alone():
    only_kpsi = {"k_x": 0.0, "k_y": 0.0, "k_psi": 16.0}
    e = 0.1                                   # the plan heads 0.1 rad to the left of the robot: e_psi = 0.1
    # v = v_r cos e_psi: v - v_r = 0.2 (cos 0.1 - 1) = -9.9917e-4 m/s;
    # omega - omega_r = v_r k_psi sin e_psi = 0.2 * 16 * 0.0998334 = 0.319467 rad/s, times b/2: 0.0351414 m/s.
    dv = 0.2 * (math.cos(e) - 1.0)
    dw = 0.2 * 16.0 * math.sin(e) * 0.11
    assert dv == pytest.approx(-9.9917e-4, rel=1e-4) and dw == pytest.approx(0.0351414, rel=1e-5)
    dl, dr = _one_sample_of_the_law(only_kpsi, robot=(0.0, 0.0, -e), ref=(0.0, 0.0, 0.0))
    assert dl == pytest.approx(0.2 * (dv - dw), rel=1e-12)        # -7.2281e-3 rad: the left wheel held back
    assert dr == pytest.approx(0.2 * (dv + dw), rel=1e-12)        # +6.8284e-3 rad: the right one ahead (turn left)
    assert dl == pytest.approx(-7.2281e-3, rel=1e-4) and dr == pytest.approx(6.8284e-3, rel=1e-4)
    # The other sign of the error turns the other way.
    dl2, dr2 = _one_sample_of_the_law(only_kpsi, robot=(0.0, 0.0, e), ref=(0.0, 0.0, 0.0))
    assert (dl2, dr2) == pytest.approx((dr, dl), rel=1e-12)
    # All gains zero: only v_r cos e_psi is left, the same on both rims, 0.2 dv = -1.9983e-4 rad.
    dl0, dr0 = _one_sample_of_the_law({"k_x": 0.0, "k_y": 0.0, "k_psi": 0.0}, robot=(0.0, 0.0, -e),
                                      ref=(0.0, 0.0, 0.0))
    assert dl0 == pytest.approx(0.2 * dv, rel=1e-12) and dr0 == pytest.approx(0.2 * dv, rel=1e-12)
    # The plan's own yaw rate adds nothing when the robot is on the plan: only the errors move the set points.
    dl, dr = _one_sample_of_the_law(only_kpsi, robot=(0.0, 0.0, 0.0), ref=(0.0, 0.0, 0.0), w_r=0.7)
    assert (dl, dr) == (0.0, 0.0)
