"""Batch experiments: TOML sweep specs, local or dask execution, a resumable result store.

The engine of ``wmr-sim sweep`` (its command line: :mod:`experiments.cli.sweep`).

Public API
----------
``load_spec(path) -> Spec``, ``parse_spec(dict)``
    Read and validate a spec (:mod:`wmr_sim.sweep.spec`; format in ``docs/sweeps.md``).
``expand(spec) -> list of {"run_id", "config"}``
    The runs of a spec.
``run_sweep(spec, out, executor=, workers=, resume=) -> SweepResult``
    Run them and store the results (:mod:`wmr_sim.sweep.runner`, :mod:`wmr_sim.store`).
``run_batch(runs)``
    What a worker executes (:mod:`wmr_sim.sweep.worker`).
"""
from __future__ import annotations

from .runner import ExecutorError, SweepResult, format_summary, run_sweep, summarise
from .spec import Spec, expand, load_spec, parameters, parse_spec, run_id
from .worker import run_batch

__all__ = ["load_spec", "parse_spec", "expand", "run_id", "parameters", "Spec", "run_sweep", "SweepResult",
           "ExecutorError", "run_batch", "summarise", "format_summary"]
