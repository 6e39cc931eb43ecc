"""Running a sweep: executors (local processes, dask), the result store, resume, signals, the summary.

Executors
---------
``local`` (default)
    ``--workers`` worker processes (:class:`~wmr_sim.sweep.worker.Child`), each fed by a thread of this
    process; no server.
``dask``
    A :class:`distributed.LocalCluster` on 127.0.0.1 (no dashboard), one
    single-threaded worker process per ``--workers``.
``dask://HOST:PORT``
    Joins a running dask scheduler; its workers need wmr-sim installed.
``inline``
    Runs in this process, one batch after the other (debugging, profiling).

On ``local`` and both dask executors a batch runs in a worker process of its own (on dask, one started by
the dask worker's thread), which reports each run as it finishes: a run whose code ends that process
(``os._exit``, a signal) or passes its time limit fails alone, with the cause, and the process is
replaced. A worker process ignores SIGINT and SIGTERM and dies with the process that started it.

The runs are grouped by model variant and cut into batches (one task each);
at most two batches per worker are in flight, so a Ctrl-C or SIGTERM stops
submitting, lets the running batches finish and stores them (a second one
stops at once). One sweep at a time writes a folder (:class:`~wmr_sim.store.FolderLock`);
``--resume`` trusts only what this sweep wrote there. Every executor runs the
same function on the same batches of the same configurations, and a run does
not depend on the history of its worker process, so results are bit-identical
across executors.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import importlib.metadata
import json
import logging
import math
import os
import platform
import re
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError, ExecutorError, StoreError
from ..progress import progress
from ..store import FolderLock, ResultStore, atomic_write_text, check_path, check_trace, schema_digest, write_json
from .spec import Spec, check_timeout, expand, load_spec
from .worker import (METRIC_NAMES, NONDETERMINISTIC, WHEEL_METRICS, Child, WorkerStartError, failed_result,
                     plant_key, run_batch, run_batch_isolated)

__all__ = ["run_sweep", "run_rows", "SweepResult", "SweepInterrupted", "ExecutorError", "make_batches", "row_schema",
           "summarise", "format_summary", "provenance", "parse_executor", "NONDETERMINISTIC"]

log = logging.getLogger(__name__)

#: Default largest batch (runs per task) and the number of batches per worker the default aims at.
MAX_BATCH = 16
BATCHES_PER_WORKER = 4
#: Seconds to wait for a dask scheduler at dask://HOST:PORT before giving up.
CONNECT_TIMEOUT_S = 5.0
#: Worker processes at most: 4 per CPU (a worker is a process of about 150 MB, MuJoCo and numpy loaded).
WORKERS_MAX = 4 * (os.cpu_count() or 1)


# -- executors --------------------------------------------------------------------------------------
def parse_executor(text: str) -> tuple[str, str | None]:
    """``"local"``, ``"dask"``, ``"inline"`` or ``"dask://HOST:PORT"`` -> (kind, address)."""
    if text in ("local", "dask", "inline"):
        return text, None
    m = re.fullmatch(r"dask://(\[[0-9a-fA-F:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})", text or "")
    if m and 0 < int(m.group(2)) < 65536:
        return "dask-remote", f"tcp://{m.group(1)}:{m.group(2)}"
    raise ConfigError(f"--executor: expected 'local', 'dask' or 'dask://HOST:PORT', got {text!r}")


@contextlib.contextmanager
def _sigint_ignored():
    """Ignore SIGINT while worker processes are spawned, process-wide: they inherit the ignore whichever thread
    spawns them (a dask LocalCluster spawns from threads of its own). A Ctrl-C meanwhile is lost."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


class _Inline:
    """This process, one batch after the other; what the runs print goes to stderr (stdout stays the
    command's). Code that ends the process (``os._exit``) ends the command: use ``local`` for outside code."""

    label = "inline"
    workers = 1

    def submit_batch(self, runs, traces, compress, timeout):
        f = cf.Future()
        try:
            with contextlib.redirect_stdout(sys.stderr):
                f.set_result(run_batch(runs, traces, compress, timeout))
        except BaseException as exc:  # noqa: BLE001 - handed back like a pool would (a Ctrl-C included)
            f.set_exception(exc)
        return f

    def close(self, abort: bool = False):
        pass


def _pool_thread_init() -> None:
    # SIGINT and SIGTERM go to the main thread (its handlers), and the worker processes this thread starts
    # inherit them blocked until they ignore them (worker.child_main).
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})


class _Local:
    """``workers`` worker processes (:class:`~wmr_sim.sweep.worker.Child`), each driven by a thread of this
    process: a batch goes to a free thread, which sends it to its process and collects each run as it
    finishes. A process that dies fails the run it was running and is replaced; the others go on."""

    def __init__(self, workers: int):
        self.workers = workers
        self.label = f"local ({workers} process{'es' if workers > 1 else ''})"
        self._tls = threading.local()
        self._children: list[Child] = []
        self._lock = threading.Lock()
        self.pool = cf.ThreadPoolExecutor(max_workers=workers, thread_name_prefix="wmr-sim-worker",
                                          initializer=_pool_thread_init)

    def _child(self) -> Child:
        c = getattr(self._tls, "child", None)
        if c is None:
            c = self._tls.child = Child()
            with self._lock:
                self._children.append(c)
        return c

    def _run(self, runs, traces, compress, timeout):
        return self._child().run_batch(runs, traces, compress, timeout)

    def submit_batch(self, runs, traces, compress, timeout):
        return self.pool.submit(self._run, runs, traces, compress, timeout)

    @property
    def deaths(self) -> int:
        return sum(c.deaths for c in self._children)

    def pids(self) -> list[int]:
        return [c.proc.pid for c in list(self._children) if c.proc is not None]

    def close(self, abort: bool = False):
        with self._lock:
            children = list(self._children)
        if abort:           # batches may be running: kill their processes, their threads then end
            for c in children:
                c.close(abort=True)
            self.pool.shutdown(wait=True, cancel_futures=True)
        else:
            self.pool.shutdown(wait=True)
            for c in children:
                c.close()


def _dask_imports():
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--executor dask needs dask.distributed, an optional dependency: "
                          "pip install 'wmr-sim[dask]'") from None
    return Client, LocalCluster


class _Dask:
    def __init__(self, workers: int | None, address: str | None = None, timeout: float = CONNECT_TIMEOUT_S):
        Client, LocalCluster = _dask_imports()
        self.cluster = None
        if address is None:
            n = workers or os.cpu_count() or 1
            import dask
            # The workers' statistical profiler samples the task thread's stack every 10 ms; with a
            # Python callback in every MuJoCo step that costs 5-10 % of the run time: off.
            try:
                # SIGINT ignored while the cluster starts: it spawns its processes from threads that already
                # run (a blocked mask here does not reach them; tried), and they inherit the ignore.
                with _sigint_ignored(), warnings.catch_warnings(), \
                        dask.config.set({"distributed.worker.profile.enabled": False}):
                    # The scheduler's plain HTTP server (no dashboard with dashboard_address=None) takes
                    # 127.0.0.1:8787 or, if taken by another cluster, a free port: not worth a warning.
                    warnings.filterwarnings("ignore", message="Port .* is already in use")
                    self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR)
                    self.client = Client(self.cluster)
                    self.client.wait_for_workers(n, timeout=120)
            except BaseException:               # a failure while starting (SIGINT is ignored): leave nothing running
                self.close(abort=True)
                raise
            self.workers = n
            self.label = f"dask LocalCluster ({n} worker process{'es' if n > 1 else ''}) at {self.cluster.scheduler_address}"
        else:
            _probe(address, timeout)
            t = time.monotonic()
            try:
                self.client = Client(address, timeout=timeout)
            except Exception as exc:  # OSError, TimeoutError, or garbage from a server that is not dask
                raise ExecutorError(f"--executor dask://{address[6:]}: no dask scheduler answered there "
                                    f"({type(exc).__name__} after {time.monotonic() - t:.1f} s); start one with "
                                    f"`dask scheduler --host 127.0.0.1 --port PORT` and workers with "
                                    f"`dask worker tcp://HOST:PORT --nthreads 1`, or use --executor local") from None
            try:
                self.client.wait_for_workers(1, timeout=timeout)
            except (OSError, TimeoutError):
                self.client.close()
                raise ExecutorError(f"--executor dask://{address[6:]}: the scheduler has no workers "
                                    f"(waited {timeout:.0f} s); start some with `dask worker {address}`") from None
            info = self.client.scheduler_info(n_workers=-1) if _accepts_n_workers(self.client) \
                else self.client.scheduler_info()
            self.workers = max(1, sum(int(w.get("nthreads", 1)) for w in info["workers"].values()))
            self.label = f"dask scheduler {address} ({self.workers} worker thread{'s' if self.workers > 1 else ''})"
        self.ex = self.client.get_executor(pure=False)

    def submit_batch(self, runs, traces, compress, timeout):
        # Each dask worker runs the batch in a worker process of its own (worker.run_batch_isolated), so
        # a run's code that ends its process or passes its limit fails that run and the dask worker lives.
        return self.ex.submit(run_batch_isolated, runs, traces, compress, timeout)

    def close(self, abort: bool = False):
        with contextlib.suppress(Exception):
            self.client.close()
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close()


def _probe(address: str, timeout: float) -> None:
    """Fail at once, in one line, when nothing listens at ``tcp://HOST:PORT`` (dask would retry until its timeout)."""
    host, port = address[6:].rsplit(":", 1)
    host = host.strip("[]")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise ExecutorError(f"--executor dask://{address[6:]}: cannot reach a dask scheduler ({why}); start one "
                            f"with `dask scheduler --host 127.0.0.1 --port PORT` and workers with "
                            f"`dask worker tcp://HOST:PORT --nthreads 1`, or use --executor local") from None


def _accepts_n_workers(client) -> bool:
    import inspect
    try:
        return "n_workers" in inspect.signature(client.scheduler_info).parameters
    except (TypeError, ValueError):
        return False


def make_executor(executor: str, workers: int | None):
    kind, address = parse_executor(executor)
    _check_workers(workers)
    if kind == "inline":
        return _Inline()
    if kind == "local":
        return _Local(workers or os.cpu_count() or 1)
    if kind == "dask":
        return _Dask(workers)
    return _Dask(None, address)


# -- batches, schema --------------------------------------------------------------------------------
def make_batches(runs: list[dict], batch_size: int | None, workers: int) -> list[list[dict]]:
    """Cut the runs into batches, grouped by model variant (plants are cached per variant in a worker)."""
    order = sorted(range(len(runs)), key=lambda i: (plant_key(runs[i]["config"]), i))
    runs = [runs[i] for i in order]
    if batch_size is None:
        batch_size = max(1, min(MAX_BATCH, math.ceil(len(runs) / (BATCHES_PER_WORKER * max(workers, 1)))))
    return [runs[i:i + batch_size] for i in range(0, len(runs), batch_size)]


def row_schema(spec: Spec):
    """pyarrow schema of the run rows of ``spec``: ids, status, configuration columns, metrics."""
    import pyarrow as pa
    from ..run.keys import ALIAS_PREFIX, lookup
    types = {"real": pa.float64(), "real_or_none": pa.float64(), "int": pa.int64(), "bool": pa.bool_(),
             "choice": pa.string(), "str": pa.string(), "path_or_none": pa.string()}

    def any_type(path):
        # An outside controller's undeclared tuning: the type of every value the spec can give it (base, grid,
        # and a distribution's: a choice's values, a randint's integers, a real-valued draw's float).
        vals = list(spec.grid.get(path, [])) + ([spec.base[path]] if path in spec.base else [])
        d = spec.random.get(path)
        if d is not None:
            vals += list(d.args) if d.kind in ("choice", "randint") else [0.0]
        if vals and all(isinstance(v, bool) for v in vals):
            return pa.bool_()
        if vals and all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
            return pa.int64()
        if vals and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            return pa.float64()
        return pa.string()
    fields = [pa.field("run_id", pa.string()), pa.field("status", pa.string()), pa.field("error", pa.string()),
              pa.field("warnings", pa.string()), pa.field("controller", pa.string())]
    if spec.samples:
        fields.append(pa.field("sample", pa.int64()))
        fields.append(pa.field("nominal", pa.string()))     # JSON: the drawn robot keys' nominal values
    for path in spec.params_used():
        if path != "controller":
            kind = lookup(path, spec.source, spec.aliases).kind
            fields.append(pa.field(path, any_type(path) if kind == "any" else types[kind]))
    fields += [pa.field(ALIAS_PREFIX + a, pa.string()) for a in spec.aliases if a in spec.controllers]
    fields += [pa.field(m, pa.int64() if m in ("fallbacks", "deadline_overruns") else pa.float64()) for m in METRIC_NAMES]
    fields += [pa.field("design_K", pa.float64()), pa.field("design_tau", pa.float64())]
    fields += [pa.field("ctrl_step_us_median", pa.float64()), pa.field("wall_s", pa.float64()),
               pa.field("config_json", pa.string()), pa.field("controller_params_json", pa.string())]
    return pa.schema(fields)


# -- provenance -------------------------------------------------------------------------------------
PACKAGES = ("wmr-sim", "mujoco", "numpy", "scipy", "control", "osqp", "daqp", "rerun-sdk", "pyarrow",
            "tqdm", "dask", "distributed")


def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def _git() -> dict:
    root = Path(__file__).resolve().parents[2]
    if not (root / ".git").exists():
        return {"commit": None, "dirty": None, "root": None}
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                timeout=5).stdout.strip() or None
        status = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                capture_output=True, text=True, timeout=5).stdout
        return {"commit": commit, "dirty": bool(status.strip()), "root": str(root)}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None, "root": str(root)}


def provenance() -> dict:
    """Package versions, git commit (if the code is a git checkout), model file hashes, machine."""
    from robot_mjcf import MODEL_DIR
    versions = {}
    for p in PACKAGES:
        try:
            versions[p] = importlib.metadata.version(p)
        except importlib.metadata.PackageNotFoundError:
            versions[p] = None
    return {
        "packages": versions,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "hostname": socket.gethostname(),
        "cpu_count": os.cpu_count(),
        "git": _git(),
        "model_files": {f.name: _sha256(f) for f in sorted(MODEL_DIR.glob("*.xml"))},
    }


# -- summary ----------------------------------------------------------------------------------------
SUMMARY_METRICS = WHEEL_METRICS + ("fallbacks", "wall_s")


def summarise(table, run_ids: set[str] | None = None) -> list[dict]:
    """Per controller and metric: runs ok / failed, median, 25 and 75 % quantiles, IQR.

    A per-wheel metric counts as the mean of the two wheels of a run; runs
    whose value is not finite (e.g. never settled) are left out of its
    statistics and counted in ``n_nan``.
    """
    rows = table.to_pylist()
    if run_ids is not None:
        rows = [r for r in rows if r["run_id"] in run_ids]
    out = []
    ctrls = sorted({r["controller"] for r in rows}, key=lambda c: (["pid", "gpc", "lqmpc"] + [c]).index(c))
    for c in ctrls:
        rs = [r for r in rows if r["controller"] == c]
        ok = [r for r in rs if r["status"] == "ok"]
        base = {"controller": c, "runs": len(rs), "ok": len(ok), "failed": len(rs) - len(ok)}
        for m in SUMMARY_METRICS:
            if m in WHEEL_METRICS:
                vals = [0.5 * (_f(r.get(f"{m}_left")) + _f(r.get(f"{m}_right"))) for r in ok]
            else:
                vals = [_f(r.get(m)) for r in ok]
            a = np.array(vals, dtype=float)
            fin = a[np.isfinite(a)]
            if fin.size:
                q25, med, q75 = (float(v) for v in np.percentile(fin, [25, 50, 75]))
            else:
                q25 = med = q75 = math.nan
            out.append({**base, "metric": m, "n": int(fin.size), "n_nan": int(a.size - fin.size),
                        "median": med, "q25": q25, "q75": q75, "iqr": q75 - q25})
    return out


def _f(v) -> float:
    return math.nan if v is None else float(v)


def format_summary(summary: list[dict]) -> str:
    """The summary as a fixed-width text table (median [IQR] per controller)."""
    if not summary:
        return "no runs"
    ctrls = list(dict.fromkeys(s["controller"] for s in summary))
    by = {(s["controller"], s["metric"]): s for s in summary}
    w = 24
    lines = ["median [IQR] over the successful runs; per-wheel metrics as the mean of both wheels",
             f"{'metric':22}" + "".join(f"{c:>{w}}" for c in ctrls)]
    first = {c: next(s for s in summary if s["controller"] == c) for c in ctrls}
    counts = {c: f"{first[c]['ok']} / {first[c]['failed']}" for c in ctrls}
    lines.append(f"{'runs ok / failed':22}" + "".join(f"{counts[c]:>{w}}" for c in ctrls))
    for m in dict.fromkeys(s["metric"] for s in summary):
        cells = []
        for c in ctrls:
            s = by[(c, m)]
            cell = "-" if not s["n"] else f"{s['median']:.4g} [{s['iqr']:.3g}]"
            if s["n_nan"]:
                cell += f" ({s['n_nan']} nan)"
            cells.append(f"{cell:>{w}}")
        lines.append(f"{m:22}" + "".join(cells))
    return "\n".join(lines)


def _write_summary(out: Path, summary: list[dict], text: str) -> None:
    import csv
    import io
    buf = io.StringIO()
    cols = ["controller", "metric", "runs", "ok", "failed", "n", "n_nan", "median", "q25", "q75", "iqr"]
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for s in summary:
        w.writerow({k: s[k] for k in cols})
    atomic_write_text(out / "summary.csv", buf.getvalue())
    atomic_write_text(out / "summary.md", "```\n" + text + "\n```\n")


# -- the sweep --------------------------------------------------------------------------------------
class SweepInterrupted(KeyboardInterrupt):
    """A second SIGINT or SIGTERM: the sweep stopped at once (its finished runs are stored). ``signum`` is the
    first signal's, so the exit status is 128 + it (130 for Ctrl-C, 143 for SIGTERM)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


@dataclass
class SweepResult:
    """What a sweep did. ``lost`` runs failed because their worker process died (or the executor lost their
    batch): they are stored as failed with the cause; ``--resume --retry-failed`` runs them again.
    ``signal`` is the signal that interrupted it (SIGINT or SIGTERM), ``bad_traces`` the stored traces that
    did not load as their run's and were rerun."""

    out: Path
    total: int
    skipped: int = 0
    ran: int = 0
    ok: int = 0
    failed: int = 0
    lost: int = 0
    interrupted: bool = False
    signal: int | None = None
    bad_traces: int = 0
    timeout: float | None = None
    elapsed_s: float = 0.0
    executor: str = ""
    summary: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    #: (seconds since the start, runs done) after each batch: throughput over time.
    timeline: list = field(default_factory=list)
    t_start: float = 0.0

    @property
    def rate_per_min(self) -> float:
        return 60.0 * self.ran / self.elapsed_s if self.elapsed_s > 0 else math.nan


def _read_manifest(path: Path) -> dict:
    """The folder's manifest ({} when there is none); StoreError when the file is not one."""
    if not path.is_file():
        return {}
    try:
        m = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise StoreError(f"{path}: not a sweep manifest ({type(exc).__name__}); expected the JSON file wmr-sim "
                         f"writes; move it away or choose another --out") from None
    if not isinstance(m, dict) or not isinstance(m.get("sessions", []), list):
        raise StoreError(f"{path}: not a sweep manifest (expected a JSON object with a 'sessions' list); move it "
                         f"away or choose another --out")
    return m


def _made_by(m: dict) -> str:
    if not m:
        return "a sweep without a manifest"
    return (f"spec {m.get('name')!r} from {m.get('spec_file')}, sha256 {str(m.get('spec_sha256'))[:12]}")


def _runs_digest(ids) -> str:
    return hashlib.sha256("\n".join(sorted(ids)).encode()).hexdigest()


def _samples(cfg: dict, cache: dict) -> int:
    """Samples of a run's trace: the length of its reference, built once per set point (the keys it reads,
    as run.definition.check_run counts them)."""
    from ..run import RunDef
    key = tuple(sorted((k, json.dumps(v, sort_keys=True)) for k, v in cfg.items()
                       if k.startswith(("setpoint.", "path.")) or k == "plant.mjcf"))
    if key not in cache:
        cache[key] = len(RunDef.from_keys({k: cfg[k] for k, _ in key}, checked=True).reference())
    return cache[key]


def _check_out(out) -> Path:
    out = check_path(out, "--out")
    try:
        if out.exists() and not out.is_dir():
            raise ConfigError(f"--out: expected a folder, got an existing file {out}")
    except OSError as exc:
        raise StoreError(f"--out {out}: cannot be used: {exc.strerror or exc}") from None
    return out


def _check_workers(workers) -> None:
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
                                or workers > WORKERS_MAX):
        raise ConfigError(f"--workers: expected an integer in [1, {WORKERS_MAX}] (each worker is a process of "
                          f"about 150 MB; this machine has {os.cpu_count()} CPUs), got {workers!r}")


def run_sweep(spec: Spec | str | os.PathLike, out: str | os.PathLike | None = None, *, executor: str = "local",
              workers: int | None = None, resume: bool = False, retry_failed: bool = False,
              show_progress: bool | None = True, batch_size: int | None = None, progress_file=None,
              timeout: float | None = None, command: str | None = None) -> SweepResult:
    """Run every run of ``spec`` not yet stored in ``out``; see the module docstring.

    Parameters
    ----------
    spec : Spec or path
        A parsed spec or a TOML file.
    out : path, optional
        Result folder (default ``out/sweeps/<spec name>``). A folder that
        already holds results needs ``resume=True``; one that another sweep is
        writing is refused (:class:`~wmr_sim.errors.StoreError`, naming its PID).
    executor : str
        ``"local"``, ``"dask"``, ``"dask://HOST:PORT"`` or ``"inline"``.
    workers : int, optional
        Worker processes (default: the number of CPUs); ignored for dask://.
    resume : bool
        Skip the runs already stored (keyed by the hash of their configuration)
        whose trace loads; refused when the folder holds runs of another spec.
    retry_failed : bool
        With ``resume``: run the stored failed runs again (their rows are replaced).
    show_progress : bool
        Progress bar on a terminal, a line per 10 % otherwise; False: silent.
    batch_size : int, optional
        Runs per task (default: the spec's, else automatic).
    timeout : float, optional
        Wall-clock limit of each run [s] (default: the spec's ``[sweep] timeout``, else none); a run past it
        fails with "timed out after S s (--timeout)" and the others go on.
    command : str, optional
        The command recorded in the manifest and the lock file (default: this process's command line).

    SIGINT and SIGTERM (in the main thread): the first stops submitting, lets the running batches finish and
    stores them (``interrupted``, ``signal``); a second raises :class:`SweepInterrupted` at once. Whatever
    ends the sweep, its worker processes end with it.
    """
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    parse_executor(executor)
    _check_workers(workers)
    timeout = check_timeout(timeout) if timeout is not None else spec.timeout
    out = _check_out(out if out is not None else Path("out") / "sweeps" / spec.name)
    runs = expand(spec)
    ids = {r["run_id"] for r in runs}
    schema = row_schema(spec)
    command = command if command is not None else shlex.join(sys.argv)
    started = _now()
    lock = FolderLock(out).acquire({"started": started, "command": command})
    pending: list = []
    try:
        with _stop_signals(pending):
            return _sweep(spec, out, runs, ids, schema, pending, executor=executor, workers=workers, resume=resume,
                          retry_failed=retry_failed, show_progress=show_progress, batch_size=batch_size,
                          progress_file=progress_file, timeout=timeout, command=command, started=started)
    except _Refused as r:               # refused before writing: the lock file goes unless it was there before
        lock.release(tidy=True)
        raise r.error from None
    finally:
        lock.release()


class _Refused(Exception):
    """A sweep that stopped before it wrote anything, with the reason (``error``)."""

    def __init__(self, error: BaseException):
        self.error = error


def _sweep(spec, out, runs, ids, schema, pending, *, executor, workers, resume, retry_failed, show_progress,
           batch_size, progress_file, timeout, command, started):
    """The sweep, with ``out`` locked. Before anything is written, any failure is re-raised as _Refused
    (the lock file and the folders made for it are tidied away)."""
    try:
        manifest_path = out / "manifest.json"
        manifest = _read_manifest(manifest_path)
        sessions = manifest.get("sessions", [])
        store = ResultStore(out, schema=schema, part_schemas={s.get("row_schema_sha256") for s in sessions
                                                              if isinstance(s, dict)} - {None})
        if store.has_results() and not resume:
            raise ConfigError(f"--out {out}: already holds sweep results; pass --resume to continue that sweep "
                              f"(finished runs are kept) or choose another --out")
        res = SweepResult(out=out, total=len(runs), executor=executor, timeout=timeout)
        done: set = set()
        bad: list = []
        if resume:
            store.remove_stale_temporaries()        # no other writer: the lock is held
            t = store.read_runs()
            stored = {r["run_id"]: r["status"] for r in t.select(["run_id", "status"]).to_pylist()}
            foreign = set(stored) - ids
            if foreign:
                raise ConfigError(
                    f"--out {out}: holds the runs of another spec ({_made_by(manifest)}): {len(foreign)} of its "
                    f"{len(stored)} stored runs are not runs of {spec.source} (spec {spec.name!r}, sha256 "
                    f"{hashlib.sha256(spec.text.encode()).hexdigest()[:12]}); expected the spec that made the "
                    f"folder or one grown from it (more samples or grid values); choose another --out")
            done = {i for i, st in stored.items() if not (retry_failed and st == "failed")}
            if spec.traces:
                cache: dict = {}
                for r in runs:
                    if stored.get(r["run_id"]) == "ok" and r["run_id"] in done:
                        why = check_trace(store.trace_path(r["run_id"]), r["run_id"], _samples(r["config"], cache))
                        if why is not None:
                            bad.append((r["run_id"], why))
                            done.discard(r["run_id"])
        todo = [r for r in runs if r["run_id"] not in done]
        res.skipped = len(runs) - len(todo)
        res.bad_traces = len(bad)
        res.t_start = time.perf_counter()
        ex = make_executor(executor, workers) if todo else None   # fails before anything is written
    except BaseException as exc:  # noqa: BLE001 - a refusal (or a Ctrl-C) before anything was written
        raise _Refused(exc) from None

    ended = session = None
    try:
        for s in sessions:              # the lock is ours: a session still 'running' was killed
            if isinstance(s, dict) and s.get("status") == "running":
                s["status"] = "killed"
        spec_hash = hashlib.sha256(spec.text.encode()).hexdigest()
        session = {"started": started, "command": command, "pid": os.getpid(), "host": socket.gethostname(),
                   "executor": executor, "workers": workers, "timeout": timeout, "resume": resume,
                   "retry_failed": retry_failed, "spec_file": spec.source, "spec_sha256": spec_hash,
                   "runs_sha256": _runs_digest(ids), "row_schema_sha256": schema_digest(schema),
                   "to_run": len(todo), "skipped": res.skipped, "bad_traces": len(bad), "status": "running"}
        manifest.update({"name": spec.name, "description": spec.description, "spec_file": spec.source,
                         "spec_sha256": spec_hash, "runs_total": len(runs), "runs_sha256": _runs_digest(ids),
                         "provenance": provenance()})
        manifest["sessions"] = sessions + [session]
        if spec.text:
            atomic_write_text(out / "spec.toml", spec.text)
        write_json(manifest_path, manifest)
        for rid, _ in bad:              # rerun below; a failed rerun leaves no stale trace behind
            with contextlib.suppress(OSError):
                store.trace_path(rid).unlink()
        if ex is not None:
            res.executor = ex.label
            session["executor_label"] = ex.label
            _drive(ex, make_batches(todo, batch_size or spec.batch_size, ex.workers), spec, store, res,
                   show_progress, progress_file, initial=res.skipped, total=len(runs), timeout=timeout,
                   pending=pending, bad=bad)
    except BaseException as exc:
        ended = exc
        raise
    finally:
        if ex is not None:
            ex.close(abort=res.interrupted or ended is not None)
        res.elapsed_s = time.perf_counter() - res.t_start
        if session is not None:
            # With an exception on its way (a second Ctrl-C, a full disk) the closing writes are attempted, and
            # theirs are dropped in its favour; the part files already on disk are whole in any case.
            with contextlib.suppress(*((Exception,) if ended is not None else ())):
                table = store.consolidate()
                res.summary = summarise(table, ids)
                _write_summary(out, res.summary, format_summary(res.summary))
                stored = {r["run_id"]: r["status"] for r in table.select(["run_id", "status"]).to_pylist()}
                manifest.update({"runs_stored": sum(1 for i in ids if i in stored),
                                 "runs_ok": sum(1 for i in ids if stored.get(i) == "ok"),
                                 "runs_failed": sum(1 for i in ids if stored.get(i) == "failed"),
                                 "executor_label": res.executor})
            status = ("interrupted" if res.interrupted and (res.signal in (None, signal.SIGINT)) else
                      "terminated" if res.interrupted else "error" if ended is not None else
                      "incomplete" if res.lost else "complete")
            session.update({"finished": _now(), "elapsed_s": res.elapsed_s, "ran": res.ran, "ok": res.ok,
                            "failed": res.failed, "lost": res.lost, "status": status,
                            **({"signal": signal.Signals(res.signal).name} if res.signal else {}),
                            **({"error": f"{type(ended).__name__}: {' '.join(str(ended).split())}"[:300]}
                               if ended is not None and not res.interrupted else {})})
            with contextlib.suppress(*((Exception,) if ended is not None else ())):
                write_json(out / "manifest.json", manifest)
    return res


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


@contextlib.contextmanager
def _stop_signals(pending: list):
    """SIGINT and SIGTERM: the first only appends to ``pending`` (acted on between batches, never in the middle
    of storing a batch, where a run's trace could land without its row); a second raises
    :class:`SweepInterrupted`. Only in the main thread (elsewhere Python gives no handlers)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_signal(signum, frame):
        pending.append(signum)
        if len(pending) > 1:
            raise SweepInterrupted(pending[0])

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)


def _drive(ex, batches, spec: Spec, store: ResultStore, res: SweepResult, show_progress, progress_file,
           initial: int, total: int, timeout, pending: list, bad: list) -> None:
    """Submit the batches (two per worker in flight), store the results as they come, handle the signals."""
    queue = deque(batches)
    inflight: dict = {}
    window = 2 * max(ex.workers, 1)
    with progress(total, f"sweep {spec.name}", file=progress_file, enabled=show_progress,
                  initial=initial) as bar:
        if bad:
            bar.write(f"{len(bad)} stored trace(s) are not their run's (run {bad[0][0]}: {bad[0][1]}); "
                      f"those runs run again")
        while queue or inflight:
            try:
                if pending and not res.interrupted:
                    res.interrupted = True
                    res.signal = pending[0]
                    queue.clear()
                    for f in [f for f in inflight if f.cancel()]:     # not started yet: drop, run nothing more
                        del inflight[f]
                    bar.write(f"interrupted ({signal.Signals(pending[0]).name}): finishing the {len(inflight)} "
                              f"running batch(es) and keeping every finished run (Ctrl-C or SIGTERM again to "
                              f"stop at once)")
                while queue and len(inflight) < window and not res.interrupted:
                    b = queue.popleft()
                    inflight[ex.submit_batch(b, spec.traces, spec.compress, timeout)] = b
                if not inflight:
                    break
                finished, _ = cf.wait(list(inflight), timeout=0.2, return_when=cf.FIRST_COMPLETED)
                for f in finished:
                    b = inflight.pop(f)
                    _collect(f, b, store, res, bar)
                store.maybe_flush()
            except KeyboardInterrupt:        # a second signal (or a Ctrl-C outside the main thread): stop now
                res.interrupted = True
                if res.signal is None:
                    res.signal = pending[0] if pending else signal.SIGINT
                for f in inflight:
                    f.cancel()
                raise


def _results(f, batch) -> list[dict]:
    """A finished batch's results; a batch the executor lost (a dask worker killed again and again, a lost
    scheduler) comes back as failed runs naming the cause (``lost``). A worker process that cannot start
    (the environment, not a run) and a Ctrl-C in this process go through."""
    try:
        return f.result()
    except (KeyboardInterrupt, WorkerStartError):
        raise
    except BaseException as exc:  # noqa: BLE001 - whatever the executor hands back fails the batch's runs
        cause = f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:300]
        return [failed_result(r, f"ExecutorError: the executor lost this run's batch ({cause})", lost=True)
                for r in batch]


def _collect(f, batch, store: ResultStore, res: SweepResult, bar) -> None:
    results = _results(f, batch)
    for r in results:
        if r["trace"] is not None:
            store.put_trace(r["run_id"], r["trace"])
        store.add(r["row"])
        res.ran += 1
        if r["row"]["status"] == "ok":
            res.ok += 1
        else:
            res.failed += 1
        if r.get("lost"):
            res.lost += 1
            res.errors.append(r["row"]["error"])
            bar.write(f"run {r['run_id']} failed: {r['row']['error']}; it is stored as failed and the sweep goes on")
    bar.update(len(results))
    res.timeline.append((time.perf_counter() - res.t_start, res.ran))


def run_rows(runs: list[dict], executor: str = "inline", workers: int | None = None,
             timeout: float | None = None) -> dict:
    """Run ``runs`` (``{"run_id", "config"}``) on an executor without a store; their rows by run id, in the
    order of ``runs`` (not of completion, so a report built from them is the same on every executor).

    For checks: nothing is written. Every run comes back with a row: a run whose worker process died, or
    whose batch the executor lost, is a failed row naming the cause; one past ``timeout`` seconds of
    wall-clock time (None: no limit) fails with "timed out after S s (--timeout)".
    """
    timeout = check_timeout(timeout)
    _check_workers(workers)
    ex = make_executor(executor, workers)
    rows: dict = {}
    try:
        futures = {ex.submit_batch(b, False, False, timeout): b for b in make_batches(runs, None, ex.workers)}
        for f in cf.as_completed(futures):
            for r in _results(f, futures[f]):
                rows[r["run_id"]] = r["row"]
    except BaseException:
        ex.close(abort=True)
        raise
    ex.close()
    return {run["run_id"]: rows[run["run_id"]] for run in runs}
