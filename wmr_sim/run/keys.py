"""The run keys: every value a run can set, by dotted path, with its kind, default, unit and check.

This table is the schema of a run definition (:class:`wmr_sim.run.RunDef`),
of sweep specs (``[base]``, ``[grid]``, ``[random]``), of check specs and of
``wmr-sim run --set KEY=VALUE``; ``docs/sweeps.md`` lists it for users.

Paths: ``controller``, ``<controller>.<tuning>`` (``gpc.lam``; an outside
controller's name likewise), ``controllers.<alias>`` (the ``module:Class`` of
an outside controller's short name), ``setpoint.*``, ``plant.*``,
``loop.friction_ff``, ``seed``, ``sample``, model edits applied through
MuJoCo's :class:`mujoco.MjSpec` (``model.*``) and the robot constants of
:mod:`wmr_sim.params` (``motor.*``, ``friction.*``, ``odometer.*``).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

from controllers.registry import CONTROLLER_NAMES

from ..errors import ConfigError
from ..setpoints import PAPER_STEP, TS

__all__ = ["Param", "parameters", "lookup", "check_value", "parse_text", "model_param", "model_nominals",
           "MODEL_PARAMS", "TYRE_NOMINAL_LOAD_N", "GRAVITY", "CONTROLLER_NAMES", "SETPOINT_KINDS", "PLANT_KINDS",
           "ACTUATIONS", "PAPER_STEP", "TS", "tuning_owner", "controller_names", "controller_param", "ALIAS_PREFIX"]

SETPOINT_KINDS = ("step", "ramp", "trapezoid", "path")
PLANT_KINDS = ("mujoco", "linear")
ACTUATIONS = ("callback", "native")
#: Table 2's nominal vertical tyre force [N] and g [m/s^2]: MuJoCo's direct solref is per unit
#: of the mass that load represents (robot_mjcf/wmr.xml, class "tyre").
TYRE_NOMINAL_LOAD_N = 10.0
GRAVITY = 9.81
#: ``controllers.<alias> = "module:Class"``: an outside controller's short name.
ALIAS_PREFIX = "controllers."
#: Named delays of ``loop.delay``; the paper's iteration times on the PIC32 at 80 MHz [s], per controller:
#: PID 0.001 s (section 4, "The computation time for one PID iteration was approximately 0.001 s"),
#: GPC 0.0067 s with constraints (section 5, Fig. 16 discussion), LQ-MPC 0.004 s with saturations
#: (section 6, Fig. 21 discussion). The coupled law was not run on the robot: it is ASSUMED to take
#: LQ-MPC's 4 ms (the same saturated law, a 2x2 gain instead of two scalars; no figure in the paper).
DELAY_NAMES = ("pic32", "measured")
PIC32_DELAY_S = {"pid": 0.001, "gpc": 0.0067, "lqmpc": 0.004, "lqmpc-mimo": 0.004}


@dataclass(frozen=True)
class Param:
    """One run key.

    Attributes
    ----------
    path : dotted name (``"gpc.lam"``)
    kind : "real", "int", "bool", "choice", "real_or_none", "path_or_none", "any"
    default : value used when a run does not set it (None: the component's own default)
    unit, doc : for the documentation and error messages
    choices : allowed values of a "choice"
    group : "controller", "tuning", "setpoint", "plant", "loop", "seed", "model", "robot"
    nominal : value a ``relative = true`` draw multiplies (None: not allowed)
    lo, hi, lo_open : the allowed range of a number (None: unbounded); ``lo_open``: ``lo`` itself excluded
    why : what the bound protects (memory, time, physics), for the error message
    """

    path: str
    kind: str
    default: Any = None
    unit: str = ""
    doc: str = ""
    choices: tuple = ()
    group: str = ""
    nominal: float | None = None
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    why: str = ""

    def expected(self) -> str:
        return {"real": "a finite number", "int": "an integer", "bool": "true or false",
                "choice": f"one of {list(self.choices)}",
                "real_or_none": "a finite number or \"none\"",
                "path_or_none": "a file path (string) or \"none\"",
                "str": "a string",
                "delay": f"a delay [s] in [0, {TS:g}) or one of {list(self.choices)}",
                "nominal": "a table of drawn robot keys and their nominal values (none: the default)",
                "any": "a number, true/false or a string"}[self.kind]


#: MJCF variations applied through MjSpec (name -> unit, doc). Nominal values are read from the model.
MODEL_PARAMS = {
    "mass_scale": ("-", "factor on the mass and inertia of every body (same shape, denser)"),
    "frame_mass": ("kg", "frame mass, inertia scaled with it (Table 1: 2.3)"),
    "motor_mass": ("kg", "mass of each motor, inertia scaled with it (Table 1: 0.37)"),
    "wheel_mass": ("kg", "mass of each driven wheel, inertia scaled with it (Table 1: 0.136)"),
    "tyre_friction": ("-", "Coulomb friction coefficient of both tyres (Table 2: dynamic 0.8)"),
    "tyre_stiffness": ("N/m", "vertical tyre stiffness (Table 2: 1e5), solref[0] = -k / (10 N / g)"),
    "tyre_damping": ("N s/m", "vertical tyre damping, solref[1] = -c / (10 N / g) (model: critical)"),
    "caster_friction": ("-", "friction coefficient of the steel-ball caster"),
    "armature": ("kg m^2", "reflected rotor inertia on each wheel joint (model README, 'Armature')"),
    "odometer_x": ("m", "longitudinal position of both odometer wheels in the frame (model: -0.07, 70 mm behind "
                         "the axle, estimated; 0 puts them on the axle line, where turning does not scrub them)"),
}


def model_nominals(mjcf: str | None = None) -> dict:
    """Nominal values of :data:`MODEL_PARAMS` for the robot MJCF ``mjcf`` (None: the shipped one), read from
    the file (the one home of geometry and inertia); nan where the model has no such element."""
    from pathlib import Path
    p = Path(mjcf) if mjcf is not None else None
    try:
        stamp = p.stat().st_mtime_ns if p is not None else None
    except OSError:
        stamp = None
    return dict(_model_nominals(None if p is None else str(p.resolve()), stamp))


@lru_cache(maxsize=16)
def _model_nominals(mjcf: str | None, stamp) -> dict:
    from ..model import load_spec as _load
    from ..tyre import solref_to_physical, tyre_load_mass
    s = _load(mjcf)
    nan = float("nan")
    tyre = s.geom("left_tyre")
    k, c = solref_to_physical(tyre.solref, tyre_load_mass(mjcf))

    def odo_x():
        try:
            return float(s.body("left_odometer").pos[0])
        except Exception:               # a robot without odometer wheels (motor encoders)
            return nan

    return {
        "mass_scale": 1.0,
        "frame_mass": float(s.body("frame").mass),
        "motor_mass": float(s.body("left_motor").mass),
        "wheel_mass": float(s.body("left_wheel").mass),
        "tyre_friction": float(tyre.friction[0]),
        "tyre_stiffness": k,
        "tyre_damping": c,
        "caster_friction": float(s.geom("caster_ball").friction[0]),
        "armature": float(s.joint("left_wheel").armature),
        "odometer_x": odo_x() if s.body("left_odometer") is not None else nan,
    }


def _robot_params() -> dict[str, Param]:
    from ..params import DEFAULT
    out = {}
    for group in ("motor", "friction", "odometer"):
        obj = getattr(DEFAULT, group)
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if isinstance(v, str):      # a choice: its values in the class's upper-case plural (SENSORS)
                out[f"{group}.{f.name}"] = Param(f"{group}.{f.name}", "choice", v, group="robot",
                                                choices=tuple(getattr(type(obj), f.name.upper() + "S")),
                                                doc=f"RobotParams.{group}.{f.name} (wmr_sim.params)")
                continue
            kind = "bool" if isinstance(v, bool) else "int" if isinstance(v, int) else "real"
            out[f"{group}.{f.name}"] = Param(f"{group}.{f.name}", kind, v, group="robot",
                                            doc=f"RobotParams.{group}.{f.name} (wmr_sim.params)",
                                            nominal=float(v) if kind == "real" else None)
    return out


def _tuning_param(name: str, k: str, kind: str, d, choices=None) -> Param:
    from controllers.qp import SOLVERS
    path = f"{name}.{k}"
    if kind == "solver":
        return Param(path, "choice", d, choices=tuple(SOLVERS), group="tuning")
    if kind == "choice":
        return Param(path, "choice", d, choices=tuple(choices or ()), group="tuning")
    if kind == "str":
        return Param(path, "str", d, group="tuning")
    nominal = float(d) if kind == "real" and isinstance(d, (int, float)) and not isinstance(d, bool) else None
    return Param(path, kind, d, group="tuning", nominal=nominal, doc=f"{name} tuning")


@lru_cache(maxsize=1)
def parameters() -> dict[str, Param]:
    """Every built-in run key, by dotted path (outside controllers' tunings: :func:`controller_param`)."""
    import controllers
    P = {}

    def add(p: Param):
        P[p.path] = p

    add(Param("controller", "choice", "gpc", choices=CONTROLLER_NAMES, group="controller",
              doc="controller of both wheels (or an outside controller: docs/controllers.md)"))
    for name in CONTROLLER_NAMES:
        dflt = controllers.defaults(name)
        choices = controllers.registry.param_choices(name)
        for k, kind in controllers.registry.param_kinds(name).items():
            add(_tuning_param(name, k, kind, dflt.get(k), choices.get(k)))
    add(Param("setpoint.kind", "choice", "step", choices=SETPOINT_KINDS, group="setpoint"))
    add(Param("setpoint.amplitude", "real", PAPER_STEP["amplitude"], "rad",
              "step height; trapezoid distance; ramp cap (if set)", group="setpoint", nominal=1.0,
              lo=-10000.0, hi=10000.0, why='10 000 rad is 500 m of rim travel'))
    add(Param("setpoint.slope", "real", 1.0, "rad/s", "ramp slope", group="setpoint", nominal=1.0,
              lo=-1000.0, hi=1000.0, why='50 x the 21 rad/s no-load wheel speed at 12 V'))
    add(Param("setpoint.v_max", "real", 2.0, "rad/s", "trapezoid cruise speed", group="setpoint", nominal=2.0,
              lo=0.0, hi=1000.0, lo_open=True, why='50 x the no-load wheel speed'))
    add(Param("setpoint.a_max", "real", 5.0, "rad/s^2", "trapezoid acceleration", group="setpoint", nominal=5.0,
              lo=0.0, hi=100000.0, lo_open=True, why='far above what 12 V can give'))
    add(Param("setpoint.t0", "real", PAPER_STEP["t0"], "s", "time of the set-point change", group="setpoint",
              nominal=1.0,
              lo=0.0, hi=DURATION_MAX_S, why='within the longest run'))
    add(Param("setpoint.duration", "real", PAPER_STEP["duration"], "s", "run length", group="setpoint",
              nominal=4.0,
              lo=0.0, hi=DURATION_MAX_S, lo_open=True, why='1 h at 100 Hz is 360 000 samples, about 70 MB of trace'))
    add(Param("setpoint.right_scale", "real", 1.0, "-",
              "right wheel set point = right_scale * left (-1: turn in place)", group="setpoint",
              lo=-100.0, hi=100.0, why="a wheel set point 100 x the other's"))
    add(Param("setpoint.path", "str", "eight", "", "with setpoint.kind = 'path': 'eight' (Bernoulli, 1 m), "
              "'square' (1 m, 0.2 m corners), 'circle' (0.5 m) or a CSV file of x, y way-points [m]",
              group="setpoint"))
    add(Param("path.v_max", "real", 0.3, "m/s", "path: rim speed limit of the faster wheel", group="path",
              lo=0.0, hi=5.0, lo_open=True, why="m/s: 5 x the motors' no-load rim speed"))
    add(Param("path.a_max", "real", 0.6, "m/s^2", "path: rim acceleration limit (tangential and from "
              "curvature change)", group="path",
              lo=0.0, hi=50.0, lo_open=True, why='m/s^2'))
    add(Param("path.a_lat", "real", 0.6, "m/s^2", "path: lateral acceleration limit", group="path",
              lo=0.0, hi=50.0, lo_open=True, why='m/s^2'))
    add(Param("path.hold", "real", 1.0, "s", "path: hold at the end", group="path",
              lo=0.0, hi=60.0, why='s'))
    add(Param("pose.feedback", "choice", "none", choices=("none", "odometry", "truth"), group="pose",
              doc="path following: 'none' (the wheel set points of the plan, open loop in the pose), "
                  "'odometry' (Kanayama's law on the odometry estimate) or 'truth' (on the true pose)"))
    add(Param("pose.k_x", "real", 5.0, "1/s", "Kanayama gain on the longitudinal error", group="pose",
              lo=0.0, hi=1000.0, why='1/s'))
    add(Param("pose.k_y", "real", 64.0, "1/m^2", "Kanayama gain on the lateral error", group="pose",
              lo=0.0, hi=100000.0, why='1/m^2'))
    add(Param("pose.k_psi", "real", 16.0, "1/m", "Kanayama gain on the heading error", group="pose",
              lo=0.0, hi=1000.0, why='1/m'))
    add(Param("odometry.track_scale", "real", 1.0, "-", "odometry's assumed odometer track / the true one "
              "(a miscalibrated estimator)", group="odometry",
              lo=0.5, hi=2.0, why='a track wrong by more than 2 x is not a calibration error'))
    add(Param("odometry.distance_scale", "real", 1.0, "-", "odometry's assumed distance per count / the true "
              "one", group="odometry",
              lo=0.5, hi=2.0, why='a count size wrong by more than 2 x is not a calibration error'))
    add(Param("plant.kind", "choice", "mujoco", choices=PLANT_KINDS, group="plant"))
    add(Param("plant.actuation", "choice", "callback", choices=ACTUATIONS, group="plant",
              doc="MuJoCo motor model: Python callback (reference) or native dcmotor"))
    add(Param("plant.timestep", "real_or_none", None, "s", "physics timestep (none: the file's 1 ms)",
              group="plant",
              lo=1e-05, hi=0.01, why='1000 physics steps per control period at most, and at least one'))
    add(Param("plant.settle", "real", 0.5, "s", "settling time at rest after loading", group="plant",
              lo=0.0, hi=10.0, why='the robot settles on its contacts in well under a second'))
    add(Param("plant.mjcf", "path_or_none", None, "", "a robot MJCF file with the named elements of "
              "robot_mjcf/README.md (none: the shipped robot_mjcf/scene.xml)", group="plant"))
    add(Param("plant.K", "real", None, "rad/s/V", "linear plant gain (default 1.715, Eq. 5)", group="plant",
              lo=0.0, hi=1000.0, lo_open=True, why="a gain of 1.7 rad/s/V is the paper's"))
    add(Param("plant.tau", "real", None, "s", "linear plant time constant (default 0.09, Eq. 5)", group="plant",
              lo=0.0001, hi=100.0, why="0.09 s is the paper's"))
    add(Param("plant.quantise", "bool", False, "", "linear plant: quantise to odometer counts", group="plant"))
    add(Param("loop.friction_ff", "real", None, "V",
              "friction feedforward of the controller (default on MuJoCo: the robot's friction.compensation_v "
              "in its nominal form, before a spec's random draws: the paper's 0.66 V on its robot; 0 on linear)",
              group="loop", lo=0.0, hi=1000.0, why='the largest supply motor.u_max allows'))
    add(Param("loop.delay", "delay", 0.0, "s", "computation delay: the voltage computed at t_k reaches the "
              "motor at t_k + delay; 'pic32': the paper's iteration times (PID 1 ms, GPC 6.7 ms, LQ-MPC 4 ms, assumed for the coupled law); "
              "'measured': each sample's compute time x loop.cpu_scale", choices=DELAY_NAMES, group="loop"))
    add(Param("loop.cpu_scale", "real", 1.0, "-", "with loop.delay = 'measured': the target's slowness "
              "against this machine (compute time factor)", group="loop",
              lo=0.0, hi=10000.0, lo_open=True, why='the target 10 000 x slower than this machine'))
    add(Param("driver.pwm_bits", "int", 0, "bits", "PWM duty-cycle resolution (0: continuous)", group="power",
              lo=0, hi=16, why='a 16-bit PWM is finer than any motor driver'))
    add(Param("driver.deadband_v", "real", 0.0, "V", "command magnitude below which the bridge outputs nothing",
              group="power",
              lo=0.0, hi=12.0, why='the 12 V supply'))
    add(Param("battery.v_open", "real_or_none", None, "V", "battery open-circuit voltage (none: an ideal "
              "12 V source); a charged lead-acid battery about 12.7 V, a tired one about 11.8 V", group="power",
              lo=0.0, hi=48.0, lo_open=True, why='the motors are rated 12 V'))
    add(Param("battery.r_internal", "real", 0.0, "ohm", "battery internal resistance: the bus voltage sags by "
              "r_internal x (|i_left| + |i_right|)", group="power",
              lo=0.0, hi=10.0, why='ohm'))
    add(Param("design.model", "str", "auto", "", "the controllers' design model: 'auto' (Eq. 5 on the paper's "
              "robot, else the model identified on the run's robot in its nominal form, before a spec's random "
              "draws), 'paper' (Eq. 5), 'identified' (identify this run's robot itself first) or a file of "
              "`wmr-sim identify --save`", group="design"))
    add(Param("design.any_robot", "bool", False, "", "use a saved design.model on another robot than the one "
              "it was identified on (refused otherwise)", group="design"))
    add(Param("nominal", "nominal", None, "", "the drawn robot keys' nominal values (set by a spec's [random] "
              "table: what the laws are designed for and the friction feedforward compensates)", group="seed"))
    add(Param("seed", "int", 0, "", "seed of the run's odometer noise", group="seed",
              lo=0, hi=2 ** 63 - 1, why='numpy seeds are non-negative'))
    add(Param("sample", "int", 0, "", "index of the random draw (set by a spec's [random] table)", group="seed",
              lo=0, hi=2 ** 63 - 1, why='a draw index'))
    for k, (unit, doc) in MODEL_PARAMS.items():    # nominal values: model_param() reads them from the MJCF
        add(Param(f"model.{k}", "real", None, unit, doc, group="model"))
    P.update(_robot_params())
    return _bounded(P)


#: Bounds of the generated run keys (model edits, robot constants): (lo, hi, lo_open, why); the keys defined
#: one by one in :func:`parameters` carry theirs in their definition. Sizes are bounded by what this machine
#: holds and runs in reasonable time, physical values by what is physically meaningful for this robot.
DURATION_MAX_S = 3600.0
#: Physics steps of one run at most (duration / timestep, the MJCF's own timestep when plant.timestep is not
#: set), and what that costs: the robot's physics step with the callback motor, measured on the project's
#: 2-core machine (AMD EPYC, shared; CPU time of 10 s runs at 1e-4 s and 1 s at 1e-5 s, PID, best of 3).
PHYSICS_STEPS_MAX = 50_000_000
PHYSICS_STEP_US = 21.0
PHYSICS_STEPS_WHY = (f"about {PHYSICS_STEPS_MAX * PHYSICS_STEP_US * 1e-6 / 60:.0f} minutes of CPU at "
                     f"~{PHYSICS_STEP_US:g} us a step, measured")
_POS = True
BOUNDS = {
    "model.mass_scale": (0.0, 100.0, _POS, 'a robot 100 x heavier'),
    "model.frame_mass": (0.0, 1000.0, _POS, 'kg'),
    "model.motor_mass": (0.0, 1000.0, _POS, 'kg'),
    "model.wheel_mass": (0.0, 1000.0, _POS, 'kg'),
    "model.tyre_friction": (0.0, 10.0, False, '-'),
    "model.tyre_stiffness": (0.0, 1000000000.0, _POS, 'N/m'),
    "model.tyre_damping": (0.0, 10000000.0, False, 'N s/m'),
    "model.caster_friction": (0.0, 10.0, False, '-'),
    "model.armature": (0.0, 10.0, False, 'kg m^2'),
    "model.odometer_x": (-0.2, 0.2, False, 'm: within the frame'),
    "motor.R": (0.0, 1000.0, _POS, 'ohm'),
    "motor.L": (0.0, 10.0, _POS, 'H'),
    "motor.Km": (0.0, 100.0, _POS, 'N m/A'),
    "motor.Kb": (0.0, 100.0, _POS, 'V s/rad'),
    "motor.B": (0.0, 100.0, False, 'N m s/rad'),
    "motor.u_max": (0.0, 1000.0, _POS, 'V'),
    "friction.compensation_v": (0.0, 100.0, False, 'V'),
    "friction.static_ratio": (1.0, 100.0, False, 'static friction is at least the Coulomb friction'),
    "friction.stribeck_speed": (0.0, 1000.0, _POS, 'rad/s'),
    "odometer.counts_per_rev": (1, 10000000, False, 'counts/rev'),
    "odometer.pulse_length": (0.0, 1.0, _POS, 'm'),
    "odometer.noise_std_counts": (0.0, 10000.0, False, 'counts'),
}


def _bounded(P: dict) -> dict:
    for path, (lo, hi, lo_open, why) in BOUNDS.items():
        P[path] = dataclasses.replace(P[path], lo=lo, hi=hi, lo_open=lo_open, why=why)
    return P


def model_param(path: str) -> Param:
    """The Param of ``model.*`` with its nominal value filled in from the MJCF (read lazily)."""
    p = parameters()[path]
    return dataclasses.replace(p, nominal=model_nominals()[path.split(".", 1)[1]])


# -- values -----------------------------------------------------------------------------------------
def _tname(v) -> str:
    return type(v).__name__


def _check_type(p: Param, v, where: str):
    bad = ConfigError(f"{where}: expected {p.expected()}, got {v!r} ({_tname(v)})")
    if v is None and p.kind in ("real_or_none", "path_or_none"):
        return None
    if p.kind == "real":
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise bad
        return float(v)
    if p.kind == "real_or_none":
        if isinstance(v, str) and v.strip().lower() == "none":
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise bad
        return float(v)
    if p.kind == "path_or_none":
        if not isinstance(v, str) or not v.strip():
            raise bad
        return None if v.strip().lower() == "none" else v
    if p.kind == "int":
        if isinstance(v, bool) or not isinstance(v, int):
            raise bad
        return int(v)
    if p.kind == "bool":
        if not isinstance(v, bool):
            raise bad
        return v
    if p.kind == "choice":
        if not isinstance(v, str) or v not in p.choices:
            raise bad
        return v
    if p.kind == "str":
        if not isinstance(v, str):
            raise bad
        return v
    if p.kind == "delay":
        if isinstance(v, str) and v in p.choices:
            return v
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 <= v < TS:
            raise bad
        return float(v)
    if p.kind == "nominal":
        if not isinstance(v, dict):
            raise bad
        out = {}
        for k, x in v.items():
            if not isinstance(k, str) or k.split(".", 1)[0] not in ("plant", "model", "motor", "friction",
                                                                        "odometer"):
                raise ConfigError(f"{where}: expected robot keys (plant.*, model.*, motor.*, friction.*, "
                                  f"odometer.*), got {k!r}")
            out[k] = None if x is None else check_value(lookup(k, f"{where}.{k}"), x, f"{where}.{k}")
        return out
    if p.kind == "any":
        if isinstance(v, float) and not math.isfinite(v):
            raise bad
        if not isinstance(v, (bool, int, float, str)):
            raise bad
        return v
    raise AssertionError(p.kind)


def check_value(p: Param, v, where: str):
    """Canonical typed value of ``v`` for parameter ``p`` (type and range) or ConfigError naming ``where``."""
    return _in_range(p, _check_type(p, v, where), where)


def _in_range(p: Param, v, where: str):
    if v is None or p.kind not in ("real", "int", "real_or_none") or (p.lo is None and p.hi is None):
        return v
    low_bad = p.lo is not None and (v < p.lo or (p.lo_open and v <= p.lo))
    if low_bad or (p.hi is not None and v > p.hi):
        lo = "-inf" if p.lo is None else f"{p.lo:g}"
        rng = f"{'(' if p.lo_open else '['}{lo}, {'inf' if p.hi is None else format(p.hi, 'g')}]"
        unit = p.unit or (p.why if p.why and " " not in p.why else "")
        unit = "" if unit == "-" else unit
        why = p.why if " " in p.why else ""
        raise ConfigError(f"{where}: expected a value in {rng}{f' {unit}' if unit else ''}, got {v:g}"
                          + (f" (bound: {why})" if why else ""))
    return v


def parse_text(p: Param, text: str, where: str):
    """Typed value of ``text`` (from ``--set KEY=VALUE``) for parameter ``p``; ConfigError otherwise.

    The kinds a controller can declare are read by the controllers' own grammar
    (:func:`controllers.registry.parse_value`), so ``--set gpc.ny=20`` and
    ``build("gpc", {"ny": "20"})`` accept and refuse the same text."""
    from controllers.errors import TuningError
    from controllers.registry import KINDS, infer_value, parse_value
    s = text.strip()
    if p.kind in ("str", "path_or_none"):
        return check_value(p, s, where)
    if p.kind in KINDS:
        try:
            v = parse_value(where, s, p.kind, p.choices)
        except TuningError as exc:
            raise ConfigError(str(exc)) from None
        return check_value(p, v, where)
    if p.kind == "delay":
        try:
            v = float(s)
        except ValueError:
            v = s
        return check_value(p, v, where)
    return check_value(p, infer_value(s), where)


def controller_names(aliases=(), used=()) -> list:
    """Every name a tuning key may start with: built-in, installed (entry points), short names, and
    the ``module:Class`` names among ``used``."""
    from controllers.registry import installed_names
    return list(CONTROLLER_NAMES) + installed_names() + list(aliases) + [c for c in used if ":" in c]


def tuning_owner(path: str, names) -> str | None:
    """The controller among ``names`` whose tuning ``path`` is (``"gpc"`` for ``"gpc.lam"``), else None."""
    best = None
    for n in names:
        if path.startswith(n + ".") and (best is None or len(n) > len(best)):
            best = n
    return best


@lru_cache(maxsize=256)
def controller_param(name: str, ref: str, key: str) -> Param:
    """The Param of tuning ``key`` of controller ``name`` (class ``ref``: itself, an entry point or module:Class)."""
    import controllers
    from controllers.registry import _accepted_names, resolve
    cls = resolve(ref)
    kinds = controllers.registry.param_kinds(ref)
    dflt = controllers.defaults(ref)
    if kinds is None:
        names = _accepted_names(cls)
        if names is not None and key not in names:
            raise ConfigError(f"unknown {name} parameter {key!r}; expected one of {sorted(names)}")
        return Param(f"{name}.{key}", "any", dflt.get(key), group="tuning", doc=f"{name} tuning")
    if key not in kinds:
        raise ConfigError(f"unknown {name} parameter {key!r}; expected one of {sorted(kinds)}")
    return _tuning_param(name, key, kinds[key], dflt.get(key), controllers.registry.param_choices(ref).get(key))


def lookup(path: str, where: str, aliases: dict | None = None) -> Param:
    """The Param at ``path``; ConfigError listing the allowed names otherwise.

    ``aliases`` maps outside controllers' short names to their ``module:Class``;
    a controller named ``module:Class`` directly is recognised by its ``:``.
    """
    P = parameters()
    aliases = aliases or {}
    if path in P:
        return model_param(path) if path.startswith("model.") else P[path]
    owner = tuning_owner(path, controller_names(aliases))
    if owner is None and ":" in path:
        # module:Class.param: the controller part is everything before the last dot after the ':'
        head, _, key = path.rpartition(".")
        if ":" in head:
            owner = head
    if owner is not None:
        key = path[len(owner) + 1:]
        if owner in CONTROLLER_NAMES:
            allowed = sorted(k.split(".", 1)[1] for k in P if k.startswith(owner + "."))
            raise ConfigError(f"{where}: unknown {owner} parameter {key!r}; expected one of {allowed}")
        try:
            return controller_param(owner, aliases.get(owner, owner), key)
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None
    head = path.split(".", 1)[0]
    groups = sorted({k.split(".", 1)[0] for k in P if "." in k})
    if "." in path and head in groups:
        allowed = sorted(k for k in P if k.startswith(head + "."))
        raise ConfigError(f"{where}: unknown parameter {path!r}; expected one of {allowed}")
    if head not in groups and "." in path:
        raise ConfigError(f"{where}: unknown parameter group {head!r}; expected one of "
                          f"{sorted(set(groups) | {'controller', 'seed'})} (or a controller name "
                          f"{list(CONTROLLER_NAMES) + sorted(aliases)} for its tuning)")
    raise ConfigError(f"{where}: unknown parameter {path!r}; expected 'controller', 'seed' or a dotted "
                      f"name in the groups {groups}")
