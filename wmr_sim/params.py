"""Motor, friction and sensor constants: the one home of each value.

Every constant carries its unit and its source. Geometry and inertia belong
to the MJCF files in ``robot_mjcf/``; the black-box design model (Eq. 5)
belongs to :mod:`controllers.models`.

References
----------
Huynh, Verlinden, Vande Wouwer (2017), J. Intell. Robot. Syst., sections 2,
3.1 and 3.2, Fig. 4 (motor parameters), Eqs. (1)-(3).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

__all__ = ["MotorParams", "FrictionParams", "OdometerParams", "RobotParams", "DEFAULT"]


@dataclass(frozen=True)
class MotorParams:
    """EMG30 gearmotor as seen from the wheel (Eqs. 1-3).

    Attributes
    ----------
    R : float
        Terminal resistance [ohm]; paper Fig. 4.
    L : float
        Terminal inductance [H]; paper Fig. 4 (neglected in the paper, and by default here).
    Km : float
        Torque constant [N m/A]; paper Fig. 4.
    Kb : float
        Back-EMF (speed) constant [V s/rad]; paper Fig. 4 (equal to Km).
    B : float
        Viscous damping of Eq. (3) [N m s/rad]; paper section 3.1.
    u_max : float
        Supply voltage limit [V]; 12 V battery (paper section 2).
    use_inductance : bool
        Integrate Eq. (1) with L instead of the algebraic current (default False, as the paper).
    """

    R: float = 4.5
    L: float = 0.004115
    Km: float = 0.5335
    Kb: float = 0.5335
    B: float = 0.005
    u_max: float = 12.0
    use_inductance: bool = False

    @property
    def steady_speed_per_volt(self) -> float:
        """Friction-compensated steady wheel speed per volt, Km / (Km Kb + R B) [rad/s/V] (derived)."""
        return self.Km / (self.Km * self.Kb + self.R * self.B)


@dataclass(frozen=True)
class FrictionParams:
    """Gearbox and wheel friction seen at the wheel joint.

    The paper balances it with a constant 0.66 V feedforward signed by the
    direction of rotation (section 3.2). The equivalent Coulomb torque is
    Km * 0.66 / R = 0.0782 N m (derived: the torque of Eqs. (1)-(2) at 0.66 V and rest). It is applied
    as the wheel joint's ``frictionloss`` (robust at rest, no chattering).

    Attributes
    ----------
    compensation_v : float
        Friction compensation voltage [V]; paper section 3.2.
    stiction : bool
        Model static friction above Coulomb friction (beyond the paper, which
        measured stiction but did not model it).
    static_ratio : float
        Static / Coulomb friction torque ratio when ``stiction`` is on [-]; assumed.
    stribeck_speed : float
        Speed [rad/s] over which static friction decays to Coulomb friction
        (exp(-(w/w_s)^2) law); assumed.
    """

    compensation_v: float = 0.66
    stiction: bool = False
    static_ratio: float = 1.5
    stribeck_speed: float = 0.5

    def coulomb_torque(self, motor: MotorParams) -> float:
        """Coulomb friction torque equivalent to ``compensation_v`` [N m] (derived: Km U / R)."""
        return motor.Km * self.compensation_v / motor.R


@dataclass(frozen=True)
class OdometerParams:
    """ISC3004 odometer (paper section 2), or encoders on the drive wheels' shafts.

    Attributes
    ----------
    counts_per_rev : int
        Pulses per revolution [1/rev] of the wheel the encoder turns with: the odometer wheel (1440,
        paper section 2) for ``"rolling"`` and ``"hinge"``, the drive wheel for ``"motor"`` (e.g. 4096).
    pulse_length : float
        Ground distance per pulse [m] (0.082 mm); paper section 2. Sets the odometer wheel's radius; not
        used by the ``"motor"`` sensor.
    noise_std_counts : float
        Standard deviation of additive measurement noise [counts] (0: none), with every sensor; beyond the paper.
    sensor : {"rolling", "hinge", "motor"}
        What the MuJoCo robot's encoder reads. ``"rolling"`` (default): the odometer wheel rolling
        without slip on the floor, as its spring bracket is built to make it (paper section 2): its
        angle relative to the frame is the ground travel of its centre along the frame's heading over
        its radius, less the frame's pitch. ``"hinge"``: the simulated wheel's own hinge angle, whose
        contact over-counts about 1 % whenever a turn drags the trailing wheel sideways (a MuJoCo
        soft-contact artefact, robot_mjcf/README.md "Odometer position"). ``"motor"``: an encoder on
        each drive wheel's shaft, counting ``counts_per_rev`` per wheel revolution of the wheel hinge's
        angle; it reads the wheel's turning, slip included, and needs no odometer wheels in the model.
        Beyond the paper.
    """

    #: Values of :attr:`sensor`.
    SENSORS = ("rolling", "hinge", "motor")

    counts_per_rev: int = 1440
    pulse_length: float = 0.082e-3
    noise_std_counts: float = 0.0
    sensor: str = "rolling"

    @property
    def radius(self) -> float:
        """Odometer wheel radius [m]: counts_per_rev * pulse_length / (2 pi) = 18.8 mm (derived)."""
        return self.counts_per_rev * self.pulse_length / (2.0 * math.pi)

    @property
    def rad_per_count(self) -> float:
        """Angle per count [rad] of the wheel the encoder turns with (odometer wheel, or drive wheel for
        ``"motor"``): 2 pi / counts_per_rev."""
        return 2.0 * math.pi / self.counts_per_rev

    def wheel_rad_per_count(self, wheel_radius: float) -> float:
        """Drive-wheel angle estimate per count [rad]: 2 pi / counts_per_rev for ``"motor"``; for the
        odometer wheels, their angle per count times r_odo / r_wheel (equal ground travel), i.e.
        pulse_length / ``wheel_radius`` [m]."""
        if self.sensor == "motor":
            return self.rad_per_count
        return self.rad_per_count * self.radius / wheel_radius


@dataclass(frozen=True)
class RobotParams:
    """All non-geometric constants of the robot, grouped; ``DEFAULT`` is the paper's robot."""

    motor: MotorParams = field(default_factory=MotorParams)
    friction: FrictionParams = field(default_factory=FrictionParams)
    odometer: OdometerParams = field(default_factory=OdometerParams)

    def with_(self, **groups) -> "RobotParams":
        """Return a copy with some groups replaced, e.g. ``p.with_(motor=replace(p.motor, R=5))``."""
        return replace(self, **groups)


DEFAULT = RobotParams()
