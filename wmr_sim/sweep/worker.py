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
import threading
import time
import warnings
from collections import OrderedDict

import numpy as np

from ..run import RunDef, canonical_json
from ..store import jsonable
from ..run.simulate import (METRIC_NAMES, RUN_METRICS, WHEEL_METRICS, build_controllers, build_plant, nominal, robot_keys,  # noqa: F401
                            controller_params, is_noisy, make_edit, simulate, trace_metrics, tuning)

__all__ = ["run_batch", "run_one", "make_edit", "build_plant", "METRIC_NAMES", "WHEEL_METRICS",
           "NONDETERMINISTIC", "clear_caches"]

#: Row columns that measure the machine, not the model (excluded from reproducibility checks).
NONDETERMINISTIC = ("wall_s", "ctrl_step_us_median")

PLANT_CACHE_SIZE = 8
CTRL_CACHE_SIZE = 32
_plants: OrderedDict = OrderedDict()
_ctrls: OrderedDict = OrderedDict()
#: MuJoCo callbacks are process-global: one run at a time per process, even on a multi-threaded dask worker.
_LOCK = threading.Lock()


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


def plant_key(rd) -> str:
    """Cache key of the plant of a run (a RunDef or its config): its plant, model and robot values."""
    if not isinstance(rd, RunDef):
        rd = RunDef.from_keys(rd, checked=True)
    return canonical_json(rd.plant_config)


# -- one run ----------------------------------------------------------------------------------------
def _plant_for(rd: RunDef):
    if is_noisy(rd):
        return build_plant(rd), None
    key = plant_key(rd)
    return _lru_get(_plants, key, lambda: build_plant(rd), PLANT_CACHE_SIZE), key


def _controllers_for(rd: RunDef):
    design = rd.get("design.model")
    robot = rd.plant_config if design == "identified" else robot_keys(nominal(rd)) if design == "auto" else None
    key = canonical_json({"name": rd.controller_ref, "tuning": tuning(rd), "design": design,
                          **({"robot": robot} if robot is not None else {})})
    loop = _lru_get(_ctrls, key, lambda: build_controllers(rd), CTRL_CACHE_SIZE)
    return (loop if getattr(loop, "mimo", False) else list(loop)), key


def _one_line(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def run_one(run: dict, traces: bool = True, compress: bool = False) -> dict:
    """Run one configuration; never raises for a failing run (it is returned as failed).

    Returns ``{"run_id", "row", "trace"}``: the table row (configuration,
    status, error, metrics, wall time) and the trace as .npz bytes (or None).
    """
    from ..store import trace_to_npz_bytes
    cfg = run["config"]
    row = {"run_id": run["run_id"], "status": "ok", "error": None, "config_json": canonical_json(cfg)}
    row.update(cfg)
    if "nominal" in cfg:                # the drawn robot keys' nominal values: one JSON column
        row["nominal"] = canonical_json(cfg["nominal"])
    t_start = time.perf_counter()
    data = None
    pkey = ckey = None
    caught = warnings.catch_warnings(record=True)
    seen = caught.__enter__()
    warnings.simplefilter("always")
    try:
        rd = RunDef.from_keys(cfg, checked=True)
        plant, pkey = _plant_for(rd)
        ctrls, ckey = _controllers_for(rd)
        row["controller_params_json"] = json.dumps(jsonable(controller_params(ctrls)), sort_keys=True, default=str,
                                                   allow_nan=False)
        tr = simulate(rd, plant=plant, controllers=ctrls)
        tr.meta.update({"run_id": run["run_id"], "config": cfg})
        row.update(trace_metrics(tr, rd))
        if "design" in tr.meta:
            row["design_K"], row["design_tau"] = tr.meta["design"]["K"], tr.meta["design"]["tau"]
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
    signal.signal(signal.SIGINT, signal.SIG_IGN)     # also discards a Ctrl-C held back since the spawn
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})   # held by the parent's _sigint_held
    import controllers  # noqa: F401
    import mujoco  # noqa: F401

    from .. import loop, metrics, plants  # noqa: F401
