"""DC-motor actuation of the wheels: the Python callback (reference) and the native fast path.

The motor of Eqs. (1)-(3), seen from the wheel:

    U = L di/dt + R i + Kb w          (Eq. 1; L = 0 by default, as in the paper)
    C_m = Km i - B w                  (Eqs. 2-3)

With L neglected the wheel torque is the closed form
``tau = Km (U - Kb w) / R - B w``. Gearbox and wheel friction is a Coulomb
torque of Km * 0.66 V / R applied as the wheel joint's ``frictionloss``
(DESIGN.md section 3); with ``FrictionParams.stiction`` the frictionloss
bound follows a Stribeck curve of the wheel speed, raised above Coulomb at
low speed.

MuJoCo callbacks are process-global: :func:`installed` sets the control
callback for the length of a ``with`` block and always restores the previous
one. Nothing is installed at import.

References
----------
Huynh, Verlinden, Vande Wouwer (2017), section 3.1, Eqs. (1)-(3).
"""
from __future__ import annotations

import contextlib
import math

import mujoco
import numpy as np

from .params import FrictionParams, MotorParams

__all__ = ["motor_torque", "DCMotorCallback", "installed", "configure_native_dcmotor"]


def motor_torque(u: float, w: float, motor: MotorParams) -> float:
    """Closed-form wheel torque [N m] of Eqs. (1)-(3) with L neglected, for voltage ``u`` [V] and speed ``w`` [rad/s]."""
    return motor.Km * (u - motor.Kb * w) / motor.R - motor.B * w


class DCMotorCallback:
    """MuJoCo control callback computing the two wheel torques from the held voltages.

    The voltages are read from :attr:`voltage` (a length-2 array, written by
    the plant at each control sample, zero-order hold in between). Per
    physics step it writes ``d.ctrl`` (torque actuators, N m), the armature
    current :attr:`current` [A] and accumulates the electrical energy
    :attr:`energy` = integral of U i dt [J] per wheel.

    Parameters
    ----------
    m : mujoco.MjModel
        The compiled model (its wheel joints' frictionloss is set here).
    dofs, actuators : array of int
        Wheel-hinge dof addresses and wheel actuator ids (left, right).
    motor, friction : params
        Constants from :mod:`wmr_sim.params`.
    """

    def __init__(self, m: mujoco.MjModel, dofs, actuators, motor: MotorParams, friction: FrictionParams):
        self.motor = motor
        self.friction = friction
        self.voltage = np.zeros(2)
        self.current = np.zeros(2)
        self.energy = np.zeros(2)
        self._dofs = [int(i) for i in dofs]
        self._acts = [int(i) for i in actuators]
        self._dt = float(m.opt.timestep)
        self._last_time = -1.0
        self.coulomb = friction.coulomb_torque(motor)
        for dof in self._dofs:
            m.dof_frictionloss[dof] = self.coulomb
        # Constants hoisted out of the per-step path.
        self._g = motor.Km / motor.R
        self._kb = motor.Kb
        self._km = motor.Km
        self._b = motor.B
        self._r = motor.R
        self._inductive = bool(motor.use_inductance and motor.L > 0)
        self._decay = math.exp(-motor.R * self._dt / motor.L) if self._inductive else 0.0
        self._stiction = bool(friction.stiction)
        self._extra = (friction.static_ratio - 1.0) * self.coulomb
        self._ws2 = friction.stribeck_speed ** 2

    def reset(self) -> None:
        """Zero the voltages, current and energy (call with the plant's reset)."""
        self.voltage[:] = 0.0
        self.current[:] = 0.0
        self.energy[:] = 0.0
        self._last_time = -1.0

    def __call__(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        qvel = d.qvel
        ctrl = d.ctrl
        new_step = d.time != self._last_time
        self._last_time = d.time
        for j in (0, 1):
            dof = self._dofs[j]
            w = qvel[dof]
            u = self.voltage[j]
            if self._inductive:
                # Eq. (1) integrated exactly over one step with w held: i -> i_ss + (i - i_ss) e^{-R dt / L}.
                if new_step:
                    i_ss = (u - self._kb * w) / self._r
                    self.current[j] = i_ss + (self.current[j] - i_ss) * self._decay
                i = self.current[j]
            else:
                i = (u - self._kb * w) / self._r          # Eq. (1) with L = 0
                self.current[j] = i
            ctrl[self._acts[j]] = self._km * i - self._b * w   # Eqs. (2)-(3)
            if new_step:
                self.energy[j] += u * i * self._dt
            if self._stiction:
                # Stribeck: frictionloss bound = Coulomb + (static - Coulomb) exp(-(w/w_s)^2).
                m.dof_frictionloss[dof] = self.coulomb + self._extra * math.exp(-w * w / self._ws2)


@contextlib.contextmanager
def installed(callback):
    """Install ``callback`` as MuJoCo's control callback for the block; restore the previous one after.

    Examples
    --------
    >>> with installed(plant.callback):   # doctest: +SKIP
    ...     mujoco.mj_step(m, d, nstep=10)
    """
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(callback)
    try:
        yield callback
    finally:
        mujoco.set_mjcb_control(previous)


def configure_native_dcmotor(spec: mujoco.MjSpec, motor: MotorParams) -> None:
    """Turn the wheel motors of ``spec`` into MuJoCo 4's native ``dcmotor`` actuators (fast path).

    Same constants as the callback: resistance R, motor constants (Km, Kb),
    optional inductance L, viscous B as the actuator damping. Control input:
    the terminal voltage [V], clamped to +-u_max by ``ctrlrange``.
    """
    for side in ("left", "right"):
        act = spec.actuator(f"{side}_wheel_motor")
        act.set_to_dcmotor(
            motorconst=[motor.Km, motor.Kb],
            resistance=motor.R,
            inductance=[motor.L if motor.use_inductance else 0.0, 0.0],
        )
        act.damping = [motor.B, 0.0, 0.0] if hasattr(act.damping, "__len__") else motor.B
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.ctrlrange = [-motor.u_max, motor.u_max]
