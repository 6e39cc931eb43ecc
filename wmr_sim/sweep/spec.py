"""Sweep specifications (TOML): parameters, validation and the expansion into runs.

A spec has four tables (see ``docs/sweeps.md``)::

    [sweep]    name, description, seed, traces, compress, batch_size
    [base]     fixed values of every run                 e.g. setpoint.t0 = 0.5
    [grid]     lists; their cartesian product            e.g. controller = ["pid", "gpc"]
    [random]   samples = N and distributions             e.g. model.mass_scale = { uniform = [0.8, 1.2] }

Every value is addressed by a dotted parameter path (:func:`parameters` lists
them all): ``controller``, ``<controller>.<tuning>`` (``gpc.lam``), ``setpoint.*``,
``plant.*``, ``loop.friction_ff``, ``seed``, model variations applied through
MuJoCo's :class:`mujoco.MjSpec` (``model.*``) and the robot constants of
:mod:`wmr_sim.params` (``motor.*``, ``friction.*``, ``odometer.*``).

Grid axes of one controller's tuning (``gpc.lam``) multiply only that
controller's runs. Random draw ``i`` is the same for every grid point (common
random numbers: the three controllers meet the same perturbed robots), and each
parameter's draw comes from its own generator seeded by (``sweep.seed``, ``i``,
the parameter path), so adding a parameter changes no other draw.

Everything is checked before any run: an unknown table, key or parameter, a
wrong type, an empty list or an unknown controller raises
:class:`~wmr_sim.errors.ConfigError` naming the key and the allowed values.
Values in range but unusable at run time (a negative mass, a divergent
tuning) make that run fail; the sweep stores the failure and goes on.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
import zlib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError

__all__ = ["Param", "Spec", "Dist", "parameters", "load_spec", "parse_spec", "expand", "run_id",
           "canonical_json", "CONTROLLER_NAMES", "MODEL_PARAMS", "TYRE_NOMINAL_LOAD_N", "GRAVITY"]

CONTROLLER_NAMES = ("pid", "gpc", "lqmpc", "lqmpc-mimo")
SETPOINT_KINDS = ("step", "ramp", "trapezoid")
PLANT_KINDS = ("mujoco", "linear")
ACTUATIONS = ("callback", "native")
#: Table 2's nominal vertical tyre force [N] and g [m/s^2]: MuJoCo's direct solref is per unit
#: of the mass that load represents (robot_mjcf/wmr.xml, class "tyre").
TYRE_NOMINAL_LOAD_N = 10.0
GRAVITY = 9.81

SECTIONS = {"sweep": "name, description, seed, traces, compress, batch_size",
            "base": "fixed parameter values", "grid": "lists of parameter values",
            "random": "samples and parameter distributions"}
SWEEP_KEYS = {"name": "str", "description": "str", "seed": "int", "traces": "bool", "compress": "bool",
              "batch_size": "int"}
DIST_KINDS = ("uniform", "normal", "loguniform", "randint", "choice")


@dataclass(frozen=True)
class Param:
    """One sweep parameter.

    Attributes
    ----------
    path : dotted name (``"gpc.lam"``)
    kind : "real", "int", "bool", "choice", "real_or_none"
    default : value used when a run does not set it (None: the component's own default)
    unit, doc : for the documentation and error messages
    choices : allowed values of a "choice"
    group : "controller", "tuning", "setpoint", "plant", "loop", "seed", "model", "robot"
    nominal : value a ``relative = true`` draw multiplies (None: not allowed)
    """

    path: str
    kind: str
    default: Any = None
    unit: str = ""
    doc: str = ""
    choices: tuple = ()
    group: str = ""
    nominal: float | None = None

    def expected(self) -> str:
        return {"real": "a finite number", "int": "an integer", "bool": "true or false",
                "choice": f"one of {list(self.choices)}",
                "real_or_none": "a finite number or \"none\""}[self.kind]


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
}


@lru_cache(maxsize=1)
def model_nominals() -> dict:
    """Nominal values of :data:`MODEL_PARAMS`, read from the MJCF (the one home of geometry and inertia)."""
    from ..model import load_spec as _load
    s = _load()
    m_n = TYRE_NOMINAL_LOAD_N / GRAVITY
    tyre = s.geom("left_tyre")
    return {
        "mass_scale": 1.0,
        "frame_mass": float(s.body("frame").mass),
        "motor_mass": float(s.body("left_motor").mass),
        "wheel_mass": float(s.body("left_wheel").mass),
        "tyre_friction": float(tyre.friction[0]),
        "tyre_stiffness": float(-tyre.solref[0] * m_n) if tyre.solref[0] < 0 else float("nan"),
        "tyre_damping": float(-tyre.solref[1] * m_n) if tyre.solref[1] < 0 else float("nan"),
        "caster_friction": float(s.geom("caster_ball").friction[0]),
        "armature": float(s.joint("left_wheel").armature),
    }


def _robot_params() -> dict[str, Param]:
    from ..params import DEFAULT
    out = {}
    for group in ("motor", "friction", "odometer"):
        obj = getattr(DEFAULT, group)
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            kind = "bool" if isinstance(v, bool) else "int" if isinstance(v, int) else "real"
            out[f"{group}.{f.name}"] = Param(f"{group}.{f.name}", kind, v, group="robot",
                                            doc=f"RobotParams.{group}.{f.name} (wmr_sim.params)",
                                            nominal=float(v) if kind == "real" else None)
    return out


@lru_cache(maxsize=1)
def parameters() -> dict[str, Param]:
    """Every parameter a spec may set, by dotted path."""
    import controllers
    from controllers.registry import PARAM_CHOICES, PARAM_KINDS
    from controllers.qp import SOLVERS
    P = {}

    def add(p: Param):
        P[p.path] = p

    add(Param("controller", "choice", "gpc", choices=CONTROLLER_NAMES, group="controller",
              doc="controller of both wheels"))
    for name in CONTROLLER_NAMES:
        dflt = controllers.defaults(name)
        for k, kind in PARAM_KINDS[name].items():
            d = dflt.get(k)
            if kind == "solver":
                add(Param(f"{name}.{k}", "choice", d, choices=tuple(SOLVERS), group="tuning"))
            elif kind == "choice":
                add(Param(f"{name}.{k}", "choice", d, choices=tuple(PARAM_CHOICES[name][k]), group="tuning"))
            else:
                nominal = float(d) if kind == "real" and isinstance(d, (int, float)) and not isinstance(d, bool) else None
                add(Param(f"{name}.{k}", kind, d, group="tuning", nominal=nominal,
                          doc=f"{name} tuning (controllers.registry)"))
    add(Param("setpoint.kind", "choice", "step", choices=SETPOINT_KINDS, group="setpoint"))
    add(Param("setpoint.amplitude", "real", 1.0, "rad", "step height; trapezoid distance; ramp cap (if set)",
              group="setpoint", nominal=1.0))
    add(Param("setpoint.slope", "real", 1.0, "rad/s", "ramp slope", group="setpoint", nominal=1.0))
    add(Param("setpoint.v_max", "real", 2.0, "rad/s", "trapezoid cruise speed", group="setpoint", nominal=2.0))
    add(Param("setpoint.a_max", "real", 5.0, "rad/s^2", "trapezoid acceleration", group="setpoint", nominal=5.0))
    add(Param("setpoint.t0", "real", 1.0, "s", "time of the set-point change", group="setpoint", nominal=1.0))
    add(Param("setpoint.duration", "real", 4.0, "s", "run length", group="setpoint", nominal=4.0))
    add(Param("setpoint.right_scale", "real", 1.0, "-",
              "right wheel set point = right_scale * left (-1: turn in place)", group="setpoint"))
    add(Param("plant.kind", "choice", "mujoco", choices=PLANT_KINDS, group="plant"))
    add(Param("plant.actuation", "choice", "callback", choices=ACTUATIONS, group="plant",
              doc="MuJoCo motor model: Python callback (reference) or native dcmotor"))
    add(Param("plant.timestep", "real_or_none", None, "s", "physics timestep (none: the file's 1 ms)",
              group="plant"))
    add(Param("plant.settle", "real", 0.5, "s", "settling time at rest after loading", group="plant"))
    add(Param("plant.K", "real", None, "rad/s/V", "linear plant gain (default 1.715, Eq. 5)", group="plant"))
    add(Param("plant.tau", "real", None, "s", "linear plant time constant (default 0.09, Eq. 5)", group="plant"))
    add(Param("plant.quantise", "bool", False, "", "linear plant: quantise to odometer counts", group="plant"))
    add(Param("loop.friction_ff", "real", None, "V",
              "friction feedforward of the controller (default: the nominal 0.66 V on MuJoCo, 0 on linear; "
              "it does not follow friction.compensation_v, which is the plant's true friction)", group="loop"))
    add(Param("seed", "int", 0, "", "seed of the run's odometer noise", group="seed"))
    for k, (unit, doc) in MODEL_PARAMS.items():    # nominal values: model_param() reads them from the MJCF
        add(Param(f"model.{k}", "real", None, unit, doc, group="model"))
    P.update(_robot_params())
    return P


def model_param(path: str) -> Param:
    """The Param of ``model.*`` with its nominal value filled in from the MJCF (read lazily)."""
    p = parameters()[path]
    return dataclasses.replace(p, nominal=model_nominals()[path.split(".", 1)[1]])


# -- values -----------------------------------------------------------------------------------------
def _tname(v) -> str:
    return type(v).__name__


def check_value(p: Param, v, where: str):
    """Canonical typed value of ``v`` for parameter ``p`` or ConfigError naming ``where``."""
    bad = ConfigError(f"{where}: expected {p.expected()}, got {v!r} ({_tname(v)})")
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
    raise AssertionError(p.kind)


def lookup(path: str, where: str) -> Param:
    """The Param at ``path``; ConfigError listing the allowed names otherwise."""
    P = parameters()
    if path in P:
        return model_param(path) if path.startswith("model.") else P[path]
    head = path.split(".", 1)[0]
    if head in CONTROLLER_NAMES:
        allowed = sorted(k.split(".", 1)[1] for k in P if k.startswith(head + "."))
        raise ConfigError(f"{where}: unknown {head} parameter {path.split('.', 1)[-1]!r}; expected one of {allowed}")
    groups = sorted({k.split(".", 1)[0] for k in P if "." in k})
    if "." in path and head in groups:
        allowed = sorted(k for k in P if k.startswith(head + "."))
        raise ConfigError(f"{where}: unknown parameter {path!r}; expected one of {allowed}")
    if head not in groups and "." in path:
        raise ConfigError(f"{where}: unknown parameter group {head!r}; expected one of "
                          f"{sorted(set(groups) | {'controller', 'seed'})} (or a controller name "
                          f"{list(CONTROLLER_NAMES)} for its tuning)")
    raise ConfigError(f"{where}: unknown parameter {path!r}; expected 'controller', 'seed' or a dotted "
                      f"name in the groups {groups}")


# -- distributions ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Dist:
    """A random draw: ``kind`` in DIST_KINDS with ``args``; ``relative`` multiplies the nominal value."""

    path: str
    kind: str
    args: tuple
    relative: bool = False
    nominal: float | None = None

    def draw(self, seed: int, sample: int, p: Param):
        rng = np.random.default_rng([seed, sample, zlib.crc32(self.path.encode())])
        k, a = self.kind, self.args
        if k == "uniform":
            v = float(rng.uniform(a[0], a[1]))
        elif k == "normal":
            v = float(rng.normal(a[0], a[1]))
        elif k == "loguniform":
            v = float(math.exp(rng.uniform(math.log(a[0]), math.log(a[1]))))
        elif k == "randint":
            return int(rng.integers(a[0], a[1], endpoint=True))
        else:  # choice
            return a[int(rng.integers(len(a)))]
        if self.relative:
            v *= self.nominal
        return v


def _parse_dist(path: str, p: Param, d, where: str) -> Dist:
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: expected a distribution table such as {{ uniform = [lo, hi] }} "
                          f"(kinds {list(DIST_KINDS)}), got {d!r} ({_tname(d)})")
    unknown = sorted(set(d) - set(DIST_KINDS) - {"relative"})
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; expected one of {list(DIST_KINDS)} "
                          f"and optionally 'relative'")
    kinds = [k for k in DIST_KINDS if k in d]
    if len(kinds) != 1:
        raise ConfigError(f"{where}: expected exactly one distribution among {list(DIST_KINDS)}, got {kinds}")
    kind = kinds[0]
    args = d[kind]
    rel = d.get("relative", False)
    if not isinstance(rel, bool):
        raise ConfigError(f"{where}.relative: expected true or false, got {rel!r} ({_tname(rel)})")
    if not isinstance(args, list):
        raise ConfigError(f"{where}.{kind}: expected a list, got {args!r} ({_tname(args)})")
    if kind == "choice":
        if not args:
            raise ConfigError(f"{where}.choice: expected a non-empty list of values")
        if rel:
            raise ConfigError(f"{where}: 'relative' applies to uniform, normal and loguniform, not choice")
        vals = tuple(check_value(p, v, f"{where}.choice[{i}]") for i, v in enumerate(args))
        return Dist(path, kind, vals)
    if kind == "randint":
        if p.kind != "int":
            raise ConfigError(f"{where}: randint draws integers, but {path} expects {p.expected()}")
        if rel or len(args) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) for v in args) \
                or args[0] > args[1]:
            raise ConfigError(f"{where}.randint: expected [lo, hi] with integers lo <= hi (both included), "
                              f"got {args!r}")
        return Dist(path, kind, (int(args[0]), int(args[1])))
    if p.kind not in ("real", "real_or_none"):
        raise ConfigError(f"{where}: {kind} draws real numbers, but {path} expects {p.expected()}; "
                          f"use choice or randint")
    names = {"uniform": "[lo, hi] with lo < hi", "normal": "[mean, std] with std > 0",
             "loguniform": "[lo, hi] with 0 < lo < hi"}[kind]
    ok = len(args) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                for v in args)
    if ok:
        a, b = float(args[0]), float(args[1])
        ok = (a < b) if kind == "uniform" else (b > 0) if kind == "normal" else (0 < a < b)
    if not ok:
        raise ConfigError(f"{where}.{kind}: expected {names}, got {args!r}")
    if rel and (p.nominal is None or not math.isfinite(p.nominal)):
        raise ConfigError(f"{where}: 'relative = true' needs a nominal value, and {path} has none; "
                          f"give absolute values")
    return Dist(path, kind, (float(args[0]), float(args[1])), rel, p.nominal if rel else None)


# -- the spec ---------------------------------------------------------------------------------------
@dataclass
class Spec:
    """A parsed, validated sweep specification."""

    name: str
    description: str = ""
    seed: int = 0
    traces: bool = True
    compress: bool = False
    batch_size: int | None = None
    base: dict = field(default_factory=dict)
    grid: dict = field(default_factory=dict)
    random: dict = field(default_factory=dict)
    samples: int = 0
    source: str = "spec"
    text: str = ""

    @property
    def controllers(self) -> list[str]:
        if "controller" in self.grid:
            return list(self.grid["controller"])
        return [self.base.get("controller", parameters()["controller"].default)]

    def params_used(self) -> list[str]:
        """Every parameter path a run of this spec may set, in a stable order."""
        P = parameters()
        used = set(self.base) | set(self.grid) | set(self.random)
        return [k for k in P if k in used]


def _flatten(table: dict, prefix: str, leaf) -> dict:
    """Nested TOML tables to dotted paths; ``leaf(path, value)`` says where to stop."""
    out = {}
    for k, v in table.items():
        path = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict) and not leaf(path, v):
            out.update(_flatten(v, path, leaf))
        else:
            out[path] = v
    return out


def _is_dist(v) -> bool:
    return isinstance(v, dict) and bool(set(v) & (set(DIST_KINDS) | {"relative"}))


def load_spec(path: str | Path) -> Spec:
    """Read and validate a TOML spec file (raises :class:`ConfigError`)."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"sweep spec: file not found: {p}") from None
    except OSError as exc:
        raise ConfigError(f"sweep spec {p}: cannot be read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
        doc = tomllib.loads(text)
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(f"sweep spec {p}: not valid TOML: {exc}") from None
    return parse_spec(doc, source=str(p), text=text, default_name=p.stem)


def parse_spec(doc: dict, source: str = "spec", text: str = "", default_name: str = "sweep") -> Spec:
    """Validate a spec given as a dict (the parsed TOML)."""
    if not isinstance(doc, dict):
        raise ConfigError(f"{source}: expected a TOML document (tables), got {_tname(doc)}")
    unknown = sorted(set(doc) - set(SECTIONS))
    if unknown:
        raise ConfigError(f"{source}: unknown table or key {unknown[0]!r}; expected the tables "
                          f"{list(SECTIONS)} ({'; '.join(f'[{k}]: {v}' for k, v in SECTIONS.items())})")
    for sec in SECTIONS:
        if sec in doc and not isinstance(doc[sec], dict):
            raise ConfigError(f"{source}: [{sec}] must be a table, got {doc[sec]!r} ({_tname(doc[sec])})")
    sw = doc.get("sweep", {})
    for k, v in sw.items():
        if k not in SWEEP_KEYS:
            raise ConfigError(f"{source}: [sweep] unknown key {k!r}; expected one of {list(SWEEP_KEYS)}")
        kind = SWEEP_KEYS[k]
        ok = (isinstance(v, str) if kind == "str" else isinstance(v, bool) if kind == "bool"
              else isinstance(v, int) and not isinstance(v, bool))
        if not ok:
            raise ConfigError(f"{source}: [sweep] {k}: expected {'a string' if kind == 'str' else 'true or false' if kind == 'bool' else 'an integer'}, "
                              f"got {v!r} ({_tname(v)})")
    if "batch_size" in sw and sw["batch_size"] < 1:
        raise ConfigError(f"{source}: [sweep] batch_size: expected an integer >= 1, got {sw['batch_size']}")
    name = sw.get("name", default_name)
    if not name or any(c in name for c in "/\\\0"):
        raise ConfigError(f"{source}: [sweep] name: expected a non-empty name without '/', got {name!r}")
    spec = Spec(name=name, description=sw.get("description", ""), seed=sw.get("seed", 0),
                traces=sw.get("traces", True), compress=sw.get("compress", False),
                batch_size=sw.get("batch_size"), source=source, text=text)

    for path, v in _flatten(doc.get("base", {}), "", lambda p, d: False).items():
        where = f"{source}: [base] {path}"
        spec.base[path] = check_value(lookup(path, where), v, where)

    for path, v in _flatten(doc.get("grid", {}), "", lambda p, d: False).items():
        where = f"{source}: [grid] {path}"
        p = lookup(path, where)
        if not isinstance(v, list):
            raise ConfigError(f"{where}: expected a list of values, got {v!r} ({_tname(v)})")
        if not v:
            raise ConfigError(f"{where}: expected a non-empty list of values ({p.expected()} each), got []")
        vals = [check_value(p, x, f"{where}[{i}]") for i, x in enumerate(v)]
        seen = set()
        for i, x in enumerate(vals):
            key = json.dumps(x)
            if key in seen:
                raise ConfigError(f"{where}[{i}]: duplicate value {x!r}; each grid value must be distinct")
            seen.add(key)
        if path in spec.base:
            raise ConfigError(f"{where}: also set in [base]; give it in one table only")
        spec.grid[path] = vals

    rnd = dict(doc.get("random", {}))
    samples = rnd.pop("samples", None)
    for path, v in _flatten(rnd, "", lambda p, d: p in parameters() or _is_dist(d)).items():
        where = f"{source}: [random] {path}"
        p = lookup(path, where)
        if path in spec.base or path in spec.grid:
            raise ConfigError(f"{where}: also set in [{'base' if path in spec.base else 'grid'}]; "
                              f"give it in one table only")
        if path == "controller":
            raise ConfigError(f"{where}: the controller cannot be drawn at random; list them in [grid] controller")
        spec.random[path] = _parse_dist(path, p, v, where)
    if samples is None:
        if spec.random:
            raise ConfigError(f"{source}: [random] samples: expected the number of draws (an integer >= 1); "
                              f"missing")
    elif isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
        raise ConfigError(f"{source}: [random] samples: expected an integer >= 1, got {samples!r} ({_tname(samples)})")
    spec.samples = int(samples or 0)

    # Tuning keys must belong to a controller of the sweep.
    ctrls = spec.controllers
    for table, keys in (("base", spec.base), ("grid", spec.grid), ("random", spec.random)):
        for path in keys:
            head = path.split(".", 1)[0]
            if head in CONTROLLER_NAMES and head not in ctrls:
                raise ConfigError(f"{source}: [{table}] {path}: controller {head!r} is not in this sweep "
                                  f"(controllers: {ctrls}); add it to [grid] controller or remove the key")
    expand(spec)                  # also checks the plant/model combinations and the set points
    return spec


# -- expansion --------------------------------------------------------------------------------------
def canonical_json(config: dict) -> str:
    """The canonical text of a run configuration (sorted keys; floats round-trip exactly)."""
    return json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False)


def run_id(config: dict) -> str:
    """Key of a run: the first 16 hex digits of SHA-256 of its canonical configuration."""
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()[:16]


def _applies(path: str, controller: str) -> bool:
    head = path.split(".", 1)[0]
    return head not in CONTROLLER_NAMES or head == controller


def expand(spec: Spec) -> list[dict]:
    """All runs of ``spec``: dicts ``{"run_id", "config"}``, in spec order.

    ``config`` holds every value the spec sets for the run (base, grid point,
    random draws), plus ``sample`` (the draw index) when the spec has a
    [random] table; anything else takes the component's default.
    """
    P = parameters()
    ctrls = spec.controllers
    runs = []
    ids = {}
    ref_checked = {}
    for c in ctrls:
        axes = [(k, v) for k, v in spec.grid.items() if k != "controller" and _applies(k, c)]
        base = {k: v for k, v in spec.base.items() if _applies(k, c)}
        base["controller"] = c
        for point in itertools.product(*[v for _, v in axes]) if axes else [()]:
            for s in range(max(spec.samples, 1)):
                cfg = dict(base)
                cfg.update({k: v for (k, _), v in zip(axes, point)})
                if spec.samples:
                    cfg["sample"] = s
                    for k, d in spec.random.items():
                        if _applies(k, c):
                            cfg[k] = d.draw(spec.seed, s, P[k])
                _check_combination(cfg, spec.source)
                skey = tuple(sorted((k, v) for k, v in cfg.items() if k.startswith("setpoint.")))
                if skey not in ref_checked:
                    ref_checked[skey] = True
                    try:
                        reference(cfg)
                    except ConfigError as exc:
                        raise ConfigError(f"{spec.source}: set point {dict(skey)}: {exc}") from None
                rid = run_id(cfg)
                if rid in ids:
                    raise ConfigError(f"{spec.source}: runs {ids[rid]} and {len(runs)} have the same "
                                      f"configuration {canonical_json(cfg)}")
                ids[rid] = len(runs)
                runs.append({"run_id": rid, "config": cfg})
    return runs


def _check_combination(cfg: dict, source: str) -> None:
    kind = cfg.get("plant.kind", "mujoco")
    if kind == "linear":
        bad = [k for k in cfg if k.split(".", 1)[0] in ("model", "motor", "friction", "odometer")
               or k in ("plant.actuation", "plant.settle", "plant.timestep")]
        if bad:
            raise ConfigError(f"{source}: {bad[0]} applies to the MuJoCo plant, but this run has "
                              f"plant.kind = 'linear' (it takes plant.K, plant.tau, plant.quantise)")
    else:
        bad = [k for k in cfg if k in ("plant.K", "plant.tau", "plant.quantise")]
        if bad:
            raise ConfigError(f"{source}: {bad[0]} applies to the linear plant, but this run has "
                              f"plant.kind = {kind!r}")


def get(cfg: dict, path: str):
    """The value of ``path`` in a run configuration, or its default."""
    if path in cfg:
        return cfg[path]
    return parameters()[path].default


def reference(cfg: dict) -> np.ndarray:
    """The (N, 2) wheel set points of a run configuration."""
    from .. import setpoints
    kind = get(cfg, "setpoint.kind")
    t0, dur = get(cfg, "setpoint.t0"), get(cfg, "setpoint.duration")
    if kind == "step":
        r = setpoints.step(get(cfg, "setpoint.amplitude"), t0, dur)
    elif kind == "ramp":
        r = setpoints.ramp(get(cfg, "setpoint.slope"), t0, dur, amplitude=cfg.get("setpoint.amplitude"))
    else:
        r = setpoints.trapezoid(get(cfg, "setpoint.amplitude"), get(cfg, "setpoint.v_max"),
                                get(cfg, "setpoint.a_max"), t0, dur)
    return np.column_stack([r, get(cfg, "setpoint.right_scale") * r])
