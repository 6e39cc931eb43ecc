"""What runs inside a worker process: one batch of runs, with plants and controllers cached.

A task is a batch of runs (task overhead is milliseconds, a 4 s MuJoCo run
about 50 ms). Building a :class:`~wmr_sim.plants.MujocoPlant` compiles the
model and settles it for 0.5 s of simulation (about 10 ms), so plants are
kept per model variant in a small LRU cache of the worker process, and the
two controllers of a tuning likewise (a constrained LQ-MPC computes its
MCAS once). Every run resets the plant to its settled state and the
controllers to rest, so a run's result does not depend on what ran before
in the same process (checked by the tests: the same spec gives bit-identical
results whatever the batching, the order and the executor).

With odometer noise (``odometer.noise_std_counts > 0``) the plant is built
anew for each run with a generator seeded by (``seed``, ``sample``), so the
noise too is independent of the history.
"""
from __future__ import annotations

import json
import math
import threading
import time
import warnings
from collections import OrderedDict

import numpy as np

from .spec import GRAVITY, TYRE_NOMINAL_LOAD_N, canonical_json, get, reference

__all__ = ["run_batch", "run_one", "make_edit", "build_plant", "METRIC_NAMES", "WHEEL_METRICS",
           "NONDETERMINISTIC", "clear_caches"]

#: Per-wheel metrics (columns ``<name>_left`` and ``<name>_right``).
WHEEL_METRICS = ("rise_time_s", "settling_time_s", "overshoot_pct", "max_abs_input_v", "input_energy_v2s",
                 "final_error_rad", "rms_error_rad", "electrical_energy_j", "slip_rad")
#: Per-run metrics.
RUN_METRICS = ("fallbacks", "final_x_m", "final_y_m", "final_yaw_rad")
METRIC_NAMES = tuple(f"{m}_{s}" for m in WHEEL_METRICS for s in ("left", "right")) + RUN_METRICS
#: Row columns that measure the machine, not the model (excluded from reproducibility checks).
NONDETERMINISTIC = ("wall_s", "ctrl_step_us_median")

PLANT_CACHE_SIZE = 8
CTRL_CACHE_SIZE = 32
_plants: OrderedDict = OrderedDict()
_ctrls: OrderedDict = OrderedDict()
#: MuJoCo callbacks are process-global: one run at a time per process, even on a multi-threaded dask worker.
_LOCK = threading.Lock()

_PLANT_GROUPS = ("plant.", "model.", "motor.", "friction.", "odometer.")


def clear_caches() -> None:
    _plants.clear()
    _ctrls.clear()


def _lru_get(cache: OrderedDict, key, build, size: int):
    if key in cache:
        cache.move_to_end(key)
        return cache[key]
    obj = build()
    cache[key] = obj
    while len(cache) > size:
        cache.popitem(last=False)
    return obj


# -- model variants ---------------------------------------------------------------------------------
def _set_mass(body, mass: float) -> None:
    """Set a body's mass, scaling its (explicit) inertia with it: same shape, other density."""
    old = float(body.mass)
    body.explicitinertial = True
    if old > 0:
        body.inertia = np.asarray(body.inertia) * (mass / old)
    body.mass = mass


def _set_friction(geom, mu: float) -> None:
    f = np.array(geom.friction, dtype=float)
    f[0] = mu
    geom.friction = f


def make_edit(model: dict):
    """``edit(spec)`` applying the ``model.*`` values of a run to a :class:`mujoco.MjSpec`.

    Absolute masses first, then ``mass_scale`` on every body. Tyre stiffness and
    damping go to the direct-format solref per unit of the nominal load's mass
    (10 N / g), as in ``robot_mjcf/wmr.xml``.
    """
    if not model:
        return None
    model = dict(model)

    def edit(spec):
        for key, bodies in (("frame_mass", ("frame",)), ("motor_mass", ("left_motor", "right_motor")),
                            ("wheel_mass", ("left_wheel", "right_wheel"))):
            if key in model:
                for b in bodies:
                    _set_mass(spec.body(b), model[key])
        if "mass_scale" in model:
            f = model["mass_scale"]
            for b in spec.bodies:
                if b.name != "world" and b.mass > 0:
                    _set_mass(b, float(b.mass) * f)
        for g in ("left_tyre", "right_tyre"):
            if "tyre_friction" in model:
                _set_friction(spec.geom(g), model["tyre_friction"])
            if "tyre_stiffness" in model or "tyre_damping" in model:
                geom = spec.geom(g)
                sr = np.array(geom.solref, dtype=float)
                m_n = TYRE_NOMINAL_LOAD_N / GRAVITY
                if "tyre_stiffness" in model:
                    sr[0] = -model["tyre_stiffness"] / m_n
                if "tyre_damping" in model:
                    sr[1] = -model["tyre_damping"] / m_n
                geom.solref = sr
        if "caster_friction" in model:
            _set_friction(spec.geom("caster_ball"), model["caster_friction"])
        if "armature" in model:
            for j in ("left_wheel", "right_wheel"):
                spec.joint(j).armature = model["armature"]

    return edit


def robot_params(cfg: dict):
    """The :class:`~wmr_sim.params.RobotParams` of a run (``motor.*``, ``friction.*``, ``odometer.*``)."""
    from dataclasses import replace

    from ..params import DEFAULT
    groups = {}
    for g in ("motor", "friction", "odometer"):
        kw = {k.split(".", 1)[1]: v for k, v in cfg.items() if k.startswith(g + ".")}
        if kw:
            groups[g] = replace(getattr(DEFAULT, g), **kw)
    return DEFAULT.with_(**groups) if groups else DEFAULT


def build_plant(cfg: dict):
    """A new plant for the run configuration ``cfg``."""
    from ..plants import LinearPlant, MujocoPlant
    if get(cfg, "plant.kind") == "linear":
        kw = {k: cfg[f"plant.{k}"] for k in ("K", "tau", "quantise") if f"plant.{k}" in cfg}
        return LinearPlant(**kw)
    params = robot_params(cfg)
    model = {k.split(".", 1)[1]: v for k, v in cfg.items() if k.startswith("model.")}
    rng = None
    if params.odometer.noise_std_counts > 0:
        rng = np.random.default_rng([int(get(cfg, "seed")), int(cfg.get("sample", 0))])
    return MujocoPlant(params, timestep=get(cfg, "plant.timestep"), actuation=get(cfg, "plant.actuation"),
                       edit=make_edit(model), rng=rng, settle=get(cfg, "plant.settle"))


def plant_key(cfg: dict) -> str:
    """Cache key of the plant of a run: its plant, model and robot values."""
    return canonical_json({k: v for k, v in cfg.items() if k.startswith(_PLANT_GROUPS)})


def _tuning(cfg: dict) -> tuple[str, dict]:
    name = get(cfg, "controller")
    return name, {k.split(".", 1)[1]: v for k, v in cfg.items() if k.startswith(name + ".")}


# -- one run ----------------------------------------------------------------------------------------
def _plant_for(cfg: dict):
    noisy = get(cfg, "plant.kind") == "mujoco" and robot_params(cfg).odometer.noise_std_counts > 0
    if noisy:
        return build_plant(cfg), None
    key = plant_key(cfg)
    return _lru_get(_plants, key, lambda: build_plant(cfg), PLANT_CACHE_SIZE), key


def _controllers_for(cfg: dict):
    import controllers
    name, tuning = _tuning(cfg)
    key = canonical_json({"name": name, **tuning})
    loop = _lru_get(_ctrls, key, lambda: controllers.build_loop(name, tuning), CTRL_CACHE_SIZE)
    return (loop if getattr(loop, "mimo", False) else list(loop)), key


def _metrics(tr, cfg: dict) -> dict:
    from ..metrics import step_metrics
    t0 = get(cfg, "setpoint.t0")
    out = {}
    for j, side in enumerate(("left", "right")):
        try:
            m = step_metrics(tr.t, tr.ref[:, j], tr.y[:, j], tr.u[:, j], t0)
        except (ValueError, ZeroDivisionError):
            m = {}
        for k in WHEEL_METRICS[:6]:
            out[f"{k}_{side}"] = float(m.get(k, math.nan))
        e = tr.ref[:, j] - tr.y[:, j]
        out[f"rms_error_rad_{side}"] = float(np.sqrt(np.mean(e * e)))
        out[f"electrical_energy_j_{side}"] = float(tr.energy[-1, j])
        out[f"slip_rad_{side}"] = float(tr.theta[-1, j] - tr.y[-1, j])
    out["fallbacks"] = int(np.sum(tr.fallbacks))
    out["final_x_m"], out["final_y_m"], out["final_yaw_rad"] = (float(v) for v in tr.pose[-1])
    return out


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def run_one(run: dict, traces: bool = True, compress: bool = False) -> dict:
    """Run one configuration; never raises for a failing run (it is returned as failed).

    Returns ``{"run_id", "row", "trace"}``: the table row (configuration,
    status, error, metrics, wall time) and the trace as .npz bytes (or None).
    """
    from ..loop import run_closed_loop
    from ..store import trace_to_npz_bytes
    cfg = run["config"]
    row = {"run_id": run["run_id"], "status": "ok", "error": None, "config_json": canonical_json(cfg)}
    row.update(cfg)
    t_start = time.perf_counter()
    data = None
    pkey = ckey = None
    caught = warnings.catch_warnings(record=True)
    seen = caught.__enter__()
    warnings.simplefilter("always")
    try:
        plant, pkey = _plant_for(cfg)
        ctrls, ckey = _controllers_for(cfg)
        first = ctrls if getattr(ctrls, "mimo", False) else ctrls[0]
        row["controller_params_json"] = json.dumps(first.params, sort_keys=True, default=str)
        ff = cfg.get("loop.friction_ff")
        if ff is None:
            from ..params import DEFAULT
            ff = DEFAULT.friction.compensation_v if plant.name == "mujoco" else 0.0
        tr = run_closed_loop(plant, ctrls, reference(cfg), friction_ff=ff)
        tr.meta.update({"run_id": run["run_id"], "config": cfg})
        row.update(_metrics(tr, cfg))
        row["ctrl_step_us_median"] = float(np.median(tr.step_us) / 2)
        if traces:
            data = trace_to_npz_bytes(tr, compress=compress)
    except Exception as exc:   # the run failed (diverged, bad tuning, ...): store it as such
        row["status"] = "failed"
        row["error"] = _one_line(exc)
        # A plant or controller left mid-failure is not reused.
        if pkey is not None:
            _plants.pop(pkey, None)
        if ckey is not None:
            _ctrls.pop(ckey, None)
    finally:
        caught.__exit__(None, None, None)
    if seen:   # Python warnings of the run (e.g. MuJoCo's at compile time) go to the row, not the terminal
        row["warnings"] = " | ".join(dict.fromkeys(" ".join(str(w.message).split()) for w in seen))
    row["wall_s"] = time.perf_counter() - t_start
    return {"run_id": run["run_id"], "row": row, "trace": data}


def run_batch(runs: list[dict], traces: bool = True, compress: bool = False) -> list[dict]:
    """Run a batch of configurations in order (the task a worker executes)."""
    with _LOCK:
        return [run_one(r, traces, compress) for r in runs]


def worker_init() -> None:
    """Initializer of local worker processes: Ctrl-C goes to the parent only; warm the imports."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import controllers  # noqa: F401
    import mujoco  # noqa: F401

    from .. import loop, metrics, plants  # noqa: F401
