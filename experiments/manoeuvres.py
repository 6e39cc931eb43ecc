"""A cornering manoeuvre on the MuJoCo robot: 1 m straight, a 90 degree turn in place, 0.5 m straight.

The manoeuvre is turned into the two wheel-angle set points by
:func:`wmr_sim.setpoints.manoeuvre` (trapezoidal profiles, rim speed <= 0.3 m/s,
acceleration <= 0.6 m/s^2), with the wheel radius and track width read from
the model. Each controller (paper tuning) tracks it; reported: wheel-angle
tracking error (RMS, max), final pose error against the planned pose,
peak terminal voltage and electrical energy.

References
----------
Huynh, Verlinden, Vande Wouwer (2017), section 2 and Fig. 3 (set points from
basic motion formulae; cornering gives the two wheels different set points).
"""
from __future__ import annotations

import math

import numpy as np

from wmr_sim.loop import Trace
from wmr_sim.run import RunDef, simulate
from wmr_sim.plants import MujocoPlant
from wmr_sim.setpoints import Manoeuvre, Straight, Turn, manoeuvre

__all__ = ["CORNERING", "cornering_setpoints", "track", "cornering_metrics"]

#: The manoeuvre: 1 m straight, turn 90 degrees left in place, 0.5 m straight.
CORNERING = (Straight(1.0), Turn(math.pi / 2), Straight(0.5))


def cornering_setpoints(plant: MujocoPlant) -> Manoeuvre:
    """Wheel set points of :data:`CORNERING` for ``plant``'s wheel radius and track width."""
    ix = plant.index
    return manoeuvre(CORNERING, ix.wheel_radius, ix.track_width)


def rundef(controller: str) -> RunDef:
    """The run of one manoeuvre: ``controller`` (its default tuning: the paper's) on the MuJoCo robot."""
    return RunDef.from_keys({"controller": controller, "plant.kind": "mujoco"}, where="cornering")


def track(controller: str, plant: MujocoPlant, man: Manoeuvre, record_bodies: bool = False) -> Trace:
    """Run ``controller`` (paper tuning) on both wheels along the manoeuvre (its set points override the run's)."""
    return simulate(rundef(controller), plant=plant, reference=man.wheels, record_bodies=record_bodies)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def cornering_metrics(tr: Trace, man: Manoeuvre) -> dict:
    """Tracking and pose metrics of one manoeuvre run."""
    err = tr.ref - tr.y
    # The robot starts where the plant settled (x of a few tenths of a mm): pose relative to the start.
    p = tr.pose - tr.pose[0]
    final = man.pose[-1]
    return {
        "tracking_rms_rad": float(np.sqrt(np.mean(err ** 2))),
        "tracking_max_rad": float(np.max(np.abs(err))),
        "final_position_error_m": float(math.hypot(p[-1, 0] - final[0], p[-1, 1] - final[1])),
        "final_heading_error_deg": float(math.degrees(_wrap(p[-1, 2] - final[2]))),
        "peak_terminal_voltage_v": float(np.max(np.abs(tr.voltage))),
        "electrical_energy_j": float(np.sum(tr.energy[-1])),
        "peak_slip_rad": float(np.max(np.abs(tr.theta - tr.y))),
        "duration_s": float(tr.t[-1]),
    }
