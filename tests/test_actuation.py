"""DC-motor callback (Eqs. 1-3) against its closed form and against MuJoCo's native dcmotor."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from conftest import PropController
from wmr_sim import actuation
from wmr_sim.loop import run_closed_loop
from wmr_sim.params import DEFAULT, MotorParams
from wmr_sim.plants import MujocoPlant
from wmr_sim.setpoints import step

# Paper, Fig. 4 and Eq. (3): R = 4.5 ohm, Km = Kb = 0.5335, B = 0.005 N m s/rad.
R, KM, KB, B = 4.5, 0.5335, 0.5335, 0.005


@pytest.mark.parametrize("u,w", [(0.0, 0.0), (12.0, 0.0), (12.0, 20.0), (-6.0, 3.0), (1.0, -2.5)])
def test_callback_torque_matches_closed_form(u, w):
    plant = MujocoPlant(settle=0.0)
    m, d = plant.model, plant.data
    ix = plant.index
    d.qvel[ix.wheel_dof[0]] = w
    d.qvel[ix.wheel_dof[1]] = -w
    plant.set_voltage(u, -u)
    cb = plant.callback.bind(d)
    cb(m, d)
    expected = KM * (u - KB * w) / R - B * w           # Eqs. (1)-(3), L = 0, by hand
    assert d.ctrl[ix.actuator[0]] == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert d.ctrl[ix.actuator[1]] == pytest.approx(-expected, rel=1e-12, abs=1e-15)
    assert actuation.motor_torque(u, w, DEFAULT.motor) == pytest.approx(expected)


def test_friction_is_the_066V_compensation():
    plant = MujocoPlant(settle=0.0)
    for dof in plant.index.wheel_dof:
        assert plant.model.dof_frictionloss[dof] == pytest.approx(KM * 0.66 / R)   # DESIGN.md section 3


def test_callback_is_installed_only_inside_the_block_and_restored():
    assert mujoco.get_mjcb_control() is None          # nothing installed at import

    def other(m, d):
        pass

    mujoco.set_mjcb_control(other)
    try:
        plant = MujocoPlant()
        with plant.session():
            # The plant's own DC-motor callback, not merely "something else" (None would pass that).
            assert mujoco.get_mjcb_control() is plant._cb
        assert mujoco.get_mjcb_control() is other
        with pytest.raises(RuntimeError):
            with actuation.installed(plant._cb):
                assert mujoco.get_mjcb_control() is plant._cb
                raise RuntimeError("boom")
        assert mujoco.get_mjcb_control() is other
    finally:
        mujoco.set_mjcb_control(None)


def test_steady_speed_per_volt_closed_form():
    # Km / (Km Kb + R B), by hand from the paper's constants: 0.5335 / 0.30713 = 1.737 rad/s/V.
    assert DEFAULT.motor.steady_speed_per_volt == pytest.approx(KM / (KM * KB + R * B))
    assert DEFAULT.motor.steady_speed_per_volt == pytest.approx(1.737, abs=1e-3)


#: Tolerances reached between the callback and the native dcmotor. Open loop (6 V for 1 s,
#: 9.5 rad travelled): 0.11 % of the travel at 1 ms, first order in the timestep (the callback
#: applies back-EMF damping explicitly, implicitfast integrates the native actuator's
#: implicitly), so halving the step halves it. Closed loop (1 rad step, P control): a count
#: crossed one sample apart feeds back through the controller (one count = 1.64e-3 rad).
NATIVE_OPEN_LOOP_REL_TOL = 2e-3
NATIVE_TOL_RAD = 4e-3


def _open_loop(timestep, actuation):
    from conftest import ConstantVoltage
    plant = MujocoPlant(timestep=timestep, actuation=actuation)
    return run_closed_loop(plant, [ConstantVoltage(6.0), ConstantVoltage(6.0)], np.zeros(101))


def test_callback_agrees_with_native_dcmotor_open_loop_to_first_order():
    ref, nat = _open_loop(1e-3, "callback"), _open_loop(1e-3, "native")
    travel = ref.theta[-1, 0]
    assert travel > 9.0
    diff = np.max(np.abs(ref.theta - nat.theta))
    assert diff < NATIVE_OPEN_LOOP_REL_TOL * travel
    diff_half = np.max(np.abs(_open_loop(5e-4, "callback").theta - _open_loop(5e-4, "native").theta))
    assert 1.7 < diff / diff_half < 2.3        # converges at first order as the timestep shrinks


def test_callback_agrees_with_native_dcmotor_in_closed_loop():
    r = step(1.0, 1.0, 4.0)
    ref = run_closed_loop(MujocoPlant(), [PropController(4.0), PropController(4.0)], r)
    nat = run_closed_loop(MujocoPlant(actuation="native"), [PropController(4.0), PropController(4.0)], r)
    assert np.max(np.abs(ref.theta - nat.theta)) < NATIVE_TOL_RAD
    assert np.max(np.abs(ref.y - nat.y)) < NATIVE_TOL_RAD
    # Electrical energy (integral of U i dt) within 2 %.
    assert nat.energy[-1, 0] == pytest.approx(ref.energy[-1, 0], rel=0.02)


def test_inductance_option_changes_little_and_energy_is_consistent():
    # L / R = 0.9 ms << tau = 90 ms: including L must barely change a slow closed-loop move.
    r = step(1.0, 0.5, 2.0)
    base = run_closed_loop(MujocoPlant(), [PropController(4.0), PropController(4.0)], r)
    ind = run_closed_loop(MujocoPlant(DEFAULT.with_(motor=MotorParams(use_inductance=True))),
                          [PropController(4.0), PropController(4.0)], r)
    assert np.max(np.abs(base.theta - ind.theta)) < 0.02
    assert ind.energy[-1, 0] == pytest.approx(base.energy[-1, 0], rel=0.05)
