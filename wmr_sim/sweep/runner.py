"""Running a sweep: executors (local processes, dask), the result store, resume, Ctrl-C, the summary.

Executors
---------
``local`` (default)
    A :class:`concurrent.futures.ProcessPoolExecutor` of ``--workers`` spawned
    processes; no server.
``dask``
    A :class:`distributed.LocalCluster` on 127.0.0.1 (no dashboard), one
    single-threaded worker process per ``--workers``.
``dask://HOST:PORT``
    Joins a running dask scheduler; its workers need wmr-sim installed.
``inline``
    Runs in this process, one batch after the other (debugging, profiling).

The runs are grouped by model variant and cut into batches (one task each);
at most two batches per worker are in flight, so a Ctrl-C stops submitting,
lets the running batches finish and stores them (a second Ctrl-C stops at
once). Every executor runs the same function on the same batches of the same
configurations, and a run does not depend on the history of its worker
process, so results are bit-identical across executors.
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import importlib.metadata
import json
import logging
import math
import multiprocessing as mp
import os
import platform
import re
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

from ..errors import ConfigError, ExecutorError
from ..progress import progress
from ..store import ResultStore, atomic_write_text, write_json
from .spec import Spec, expand, load_spec
from .worker import METRIC_NAMES, NONDETERMINISTIC, WHEEL_METRICS, plant_key, run_batch, worker_init

__all__ = ["run_sweep", "SweepResult", "ExecutorError", "make_batches", "row_schema", "summarise",
           "format_summary", "provenance", "parse_executor", "NONDETERMINISTIC"]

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
def _sigint_held():
    """Spawn local workers with SIGINT blocked: a process inherits the mask of the thread that starts it,
    so a Ctrl-C that reaches a worker before its initializer runs cannot kill it (worker_init ignores
    SIGINT, which discards a pending one, then unblocks it). The parent's handler stays in place: a
    Ctrl-C meanwhile is handled by it, at once or when this block ends, never lost. (Ignoring SIGINT in
    the parent instead lost a Ctrl-C sent while a worker was being spawned: that sweep ran to its end
    and exited 0.) Where signals cannot be blocked, SIGINT is ignored while the workers are spawned."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if not hasattr(signal, "pthread_sigmask"):
        with _sigint_ignored():
            yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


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
    label = "inline"
    workers = 1

    def submit(self, fn, *args):
        f = cf.Future()
        try:
            f.set_result(fn(*args))
        except BaseException as exc:  # noqa: BLE001 - handed back like a pool would
            f.set_exception(exc)
        return f

    def close(self, abort: bool = False):
        pass


class _Local:
    def __init__(self, workers: int):
        self.workers = workers
        self.label = f"local ({workers} process{'es' if workers > 1 else ''})"
        self.pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                                           initializer=worker_init)

    def submit(self, fn, *args):
        # A submit can spawn a worker: it must start with SIGINT held back, or a Ctrl-C that arrives
        # before worker_init runs kills it and every batch in flight is lost (the parent handles
        # Ctrl-C and lets running batches finish).
        with _sigint_held():
            return self.pool.submit(fn, *args)

    def close(self, abort: bool = False):
        if abort:
            procs = list((getattr(self.pool, "_processes", None) or {}).values())
            self.pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:          # our own worker processes, by their handles
                with contextlib.suppress(Exception):
                    p.terminate()
        else:
            self.pool.shutdown(wait=True)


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

    def submit(self, fn, *args):
        return self.ex.submit(fn, *args)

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
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
                                or workers > WORKERS_MAX):
        raise ConfigError(f"--workers: expected an integer in [1, {WORKERS_MAX}] (each worker is a process of "
                          f"about 150 MB; this machine has {os.cpu_count()} CPUs), got {workers!r}")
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
@dataclass
class SweepResult:
    """What a sweep did. ``lost`` runs were in batches whose worker died: rerun them with ``--resume``."""

    out: Path
    total: int
    skipped: int = 0
    ran: int = 0
    ok: int = 0
    failed: int = 0
    lost: int = 0
    interrupted: bool = False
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


def run_sweep(spec: Spec | str | os.PathLike, out: str | os.PathLike | None = None, *, executor: str = "local",
              workers: int | None = None, resume: bool = False, retry_failed: bool = False,
              show_progress: bool | None = True,
              batch_size: int | None = None, progress_file=None) -> SweepResult:
    """Run every run of ``spec`` not yet stored in ``out``; see the module docstring.

    Parameters
    ----------
    spec : Spec or path
        A parsed spec or a TOML file.
    out : path, optional
        Result folder (default ``out/sweeps/<spec name>``). A folder that
        already holds results needs ``resume=True``.
    executor : str
        ``"local"``, ``"dask"``, ``"dask://HOST:PORT"`` or ``"inline"``.
    workers : int, optional
        Worker processes (default: the number of CPUs); ignored for dask://.
    resume : bool
        Skip the runs already stored (keyed by the hash of their configuration).
    retry_failed : bool
        With ``resume``: run the stored failed runs again (their rows are replaced).
    show_progress : bool
        Progress bar on a terminal, a line per 10 % otherwise; False: silent.
    batch_size : int, optional
        Runs per task (default: the spec's, else automatic).
    """
    if not isinstance(spec, Spec):
        spec = load_spec(spec)
    kind, _ = parse_executor(executor)
    out = Path(out) if out is not None else Path("out") / "sweeps" / spec.name
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out: expected a folder, got an existing file {out}")
    runs = expand(spec)
    schema = row_schema(spec)
    store = ResultStore(out, schema=schema)
    if store.has_results() and not resume:
        raise ConfigError(f"--out {out}: already holds sweep results; pass --resume to continue that sweep "
                          f"(finished runs are kept) or choose another --out")
    if resume:
        store.remove_stale_temporaries()
    done = set()
    if resume:
        t = store.read_runs()
        done = {r["run_id"] for r in t.select(["run_id", "status"]).to_pylist()
                if not (retry_failed and r["status"] == "failed")} if t.num_rows else set()
    todo = [r for r in runs if r["run_id"] not in done]
    res = SweepResult(out=out, total=len(runs), skipped=len(runs) - len(todo), executor=executor)

    t0 = res.t_start = time.perf_counter()
    ex = make_executor(executor, workers) if todo else None   # fails before anything is written

    manifest_path = out / "manifest.json"
    manifest = {}
    if resume and manifest_path.is_file():
        with contextlib.suppress(OSError, ValueError):
            manifest = json.loads(manifest_path.read_text())
    spec_hash = hashlib.sha256(spec.text.encode()).hexdigest()
    session = {"started": _now(), "executor": executor, "workers": workers, "resume": resume,
               "spec_sha256": spec_hash, "to_run": len(todo), "skipped": res.skipped, "status": "running"}
    manifest.update({"name": spec.name, "description": spec.description, "spec_file": spec.source,
                     "spec_sha256": spec_hash, "runs_total": len(runs), "provenance": provenance()})
    manifest.setdefault("sessions", []).append(session)
    try:
        if spec.text:
            atomic_write_text(out / "spec.toml", spec.text)
        write_json(manifest_path, manifest)
    except BaseException:
        if ex is not None:
            ex.close(abort=True)
        raise

    try:
        if ex is not None:
            res.executor = ex.label
            session["executor_label"] = ex.label
            _drive(ex, make_batches(todo, batch_size or spec.batch_size, ex.workers), spec, store, res,
                   show_progress, progress_file, initial=res.skipped, total=len(runs))
    finally:
        if ex is not None:
            ex.close(abort=res.interrupted)
        res.elapsed_s = time.perf_counter() - t0
        table = store.consolidate()
        ids = {r["run_id"] for r in runs}
        res.summary = summarise(table, ids)
        text = format_summary(res.summary)
        _write_summary(out, res.summary, text)
        stored = {r["run_id"]: r["status"] for r in table.select(["run_id", "status"]).to_pylist()}
        session.update({"finished": _now(), "elapsed_s": res.elapsed_s, "ran": res.ran, "ok": res.ok,
                        "failed": res.failed, "lost": res.lost,
                        "status": "interrupted" if res.interrupted else ("incomplete" if res.lost else "complete")})
        manifest.update({"runs_stored": sum(1 for i in ids if i in stored),
                         "runs_ok": sum(1 for i in ids if stored.get(i) == "ok"),
                         "runs_failed": sum(1 for i in ids if stored.get(i) == "failed"),
                         "executor_label": res.executor})
        write_json(manifest_path, manifest)
    return res


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


@contextlib.contextmanager
def _deferred_sigint(pending: list):
    """First Ctrl-C only sets ``pending`` (acted on between batches, never in the middle of storing a
    batch, where a run's trace could land without its row); a second one raises KeyboardInterrupt."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_sigint(signum, frame):
        pending.append(signum)
        if len(pending) > 1:
            raise KeyboardInterrupt

    old = signal.signal(signal.SIGINT, on_sigint)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _drive(ex, batches, spec: Spec, store: ResultStore, res: SweepResult, show_progress, progress_file,
           initial: int, total: int) -> None:
    """Submit the batches (two per worker in flight), store the results as they come, handle Ctrl-C."""
    queue = deque(batches)
    inflight: dict = {}
    window = 2 * max(ex.workers, 1)
    pending: list = []
    with progress(total, f"sweep {spec.name}", file=progress_file, enabled=show_progress,
                  initial=initial) as bar, _deferred_sigint(pending):
        while queue or inflight:
            try:
                if pending and not res.interrupted:
                    res.interrupted = True
                    queue.clear()
                    for f in [f for f in inflight if f.cancel()]:     # not started yet: drop, run nothing more
                        del inflight[f]
                    bar.write(f"interrupted: finishing the {len(inflight)} running batch(es) and keeping every "
                              f"finished run (Ctrl-C again to stop at once)")
                while queue and len(inflight) < window and not res.interrupted:
                    b = queue.popleft()
                    inflight[ex.submit(run_batch, b, spec.traces, spec.compress)] = b
                if not inflight:
                    break
                finished, _ = cf.wait(list(inflight), timeout=0.2, return_when=cf.FIRST_COMPLETED)
                for f in finished:
                    b = inflight.pop(f)
                    _collect(f, b, store, res, bar)
                store.maybe_flush()
            except KeyboardInterrupt:        # second Ctrl-C (or one outside the main thread): stop now
                res.interrupted = True
                for f in inflight:
                    f.cancel()
                raise


def _collect(f, batch, store: ResultStore, res: SweepResult, bar) -> None:
    try:
        results = f.result()
    except (cf.CancelledError, Exception) as exc:  # the worker died or the task could not run
        res.lost += len(batch)
        msg = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
        res.errors.append(msg)
        bar.write(f"lost a batch of {len(batch)} run(s) ({msg}); they are not stored: rerun with --resume")
        return
    for r in results:
        if r["trace"] is not None:
            store.put_trace(r["run_id"], r["trace"])
        store.add(r["row"])
        res.ran += 1
        if r["row"]["status"] == "ok":
            res.ok += 1
        else:
            res.failed += 1
    bar.update(len(results))
    res.timeline.append((time.perf_counter() - res.t_start, res.ran))


def run_rows(runs: list[dict], *, executor: str = "inline", workers: int | None = None) -> dict:
    """Run ``runs`` (``{"run_id", "config"}``) on an executor without a store; their rows by run id, in the
    order of ``runs`` (not of completion, so a report built from them is the same on every executor).

    For checks: nothing is written, a lost batch raises :class:`ExecutorError`.
    """
    ex = make_executor(executor, workers)
    rows: dict = {}
    try:
        futures = [ex.submit(run_batch, b, False, False) for b in make_batches(runs, None, ex.workers)]
        for f in cf.as_completed(futures):
            try:
                results = f.result()
            except Exception as exc:   # the worker died or the task could not run
                raise ExecutorError(f"a batch of runs was lost with its worker: {type(exc).__name__}: "
                                    f"{' '.join(str(exc).split())}") from None
            for r in results:
                rows[r["run_id"]] = r["row"]
    except BaseException:
        ex.close(abort=True)
        raise
    ex.close()
    return {run["run_id"]: rows[run["run_id"]] for run in runs}
