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

Outside code (a user's controller) runs inside :func:`run_one`, which turns
whatever it raises into a failed run: an exception, ``SystemExit``, and a
run past its wall-clock limit (``timeout``). Code that ends its process
(``os._exit``, a signal) cannot be caught in that process, so the local and
dask executors run batches in a :class:`Child` process: a persistent worker
process that reports each run as it finishes; when it dies, the run it was
running is failed with the cause, a new process is started and the batch
goes on. A child ignores SIGINT and SIGTERM (the parent decides when to
stop), dies with its parent (``PR_SET_PDEATHSIG`` on Linux, and a thread
watching ``os.getppid()``), and writes anything printed to stdout on stderr.
"""
from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
import warnings
from collections import OrderedDict

import numpy as np

from ..errors import ExecutorError
from ..run import RunDef, canonical_json
from ..run.boundary import TimeUp
from ..store import jsonable
from ..run.simulate import (METRIC_NAMES, RUN_METRICS, WHEEL_METRICS, build_controllers, build_plant, nominal, robot_keys,  # noqa: F401
                            controller_params, is_noisy, make_edit, simulate, trace_metrics, tuning)

__all__ = ["run_batch", "run_one", "make_edit", "build_plant", "METRIC_NAMES", "WHEEL_METRICS",
           "NONDETERMINISTIC", "clear_caches", "failed_result", "Child", "run_batch_isolated",
           "WorkerStartError", "CHILD_MARK"]

#: Row columns that measure the machine, not the model (excluded from reproducibility checks).
NONDETERMINISTIC = ("wall_s", "ctrl_step_us_median")

PLANT_CACHE_SIZE = 8
CTRL_CACHE_SIZE = 32
_plants: OrderedDict = OrderedDict()
_ctrls: OrderedDict = OrderedDict()
#: MuJoCo callbacks are process-global: one run at a time per process, even on a multi-threaded dask worker.
_LOCK = threading.Lock()
#: True in a worker process started by :class:`Child` (it ignores SIGINT: a KeyboardInterrupt there comes from code).
_IN_CHILD = False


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


def _raised_by(exc: BaseException, cfg: dict) -> str:
    """A BaseException that is not an Exception (SystemExit, ...) from outside code, as one line naming where."""
    tb = exc.__traceback__
    where = ""
    while tb is not None:
        if tb.tb_next is None:
            where = f" at {os.path.basename(tb.tb_frame.f_code.co_filename)}:{tb.tb_lineno}"
        tb = tb.tb_next
    what = " ".join(repr(exc).split())[:200]
    return (f"{what} raised by controller {cfg.get('controller')!r}{where}; expected a voltage or an exception "
            f"from the run's code, not the end of its process")


def _ctrl_c_possible() -> bool:
    """A KeyboardInterrupt can be a user's Ctrl-C only in the main thread of a process that is not a worker."""
    return not _IN_CHILD and threading.current_thread() is threading.main_thread()


#: Raised in a run that passed its wall-clock limit: the boundary's own (a BaseException that outside code's
#: ``except Exception`` does not swallow, and that the outside-controller guard lets through).
_RunTimeout = TimeUp


class _Deadline:
    """Wall-clock limit of one run. In a main thread: ``setitimer(ITIMER_REAL)`` and a SIGALRM handler raising
    :class:`_RunTimeout`, repeated every :attr:`REPEAT_S` until the run ends (code that swallows it is hit
    again); elsewhere a watchdog thread raises it asynchronously in the run's thread (between Python
    bytecodes). ``fired`` tells whether the limit was reached, even if the run's code swallowed every raise."""

    REPEAT_S = 0.1

    def __init__(self, seconds: float | None):
        self.seconds = seconds
        self.fired = False
        self.armed = False
        self._mode = None

    def __enter__(self):
        if self.seconds is None:
            return self
        if threading.current_thread() is threading.main_thread() and hasattr(signal, "setitimer"):
            self._mode = "alarm"
            self._old_handler = signal.signal(signal.SIGALRM, self._on_alarm)
            self._t0 = time.monotonic()
            self.armed = True
            self._old_timer = signal.setitimer(signal.ITIMER_REAL, self.seconds, self.REPEAT_S)
        else:
            self._mode = "thread"
            self._tid = threading.get_ident()
            self._stop = threading.Event()
            self._guard = threading.Lock()
            self.armed = True
            self._watch = threading.Thread(target=self._watchdog, name="wmr-sim-run-deadline", daemon=True)
            self._watch.start()
        return self

    def _on_alarm(self, signum, frame):
        if self.armed:
            self.fired = True
            raise _RunTimeout

    def _watchdog(self):
        import ctypes
        if self._stop.wait(self.seconds):
            return
        while True:
            with self._guard:
                if not self.armed:
                    return
                self.fired = True
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self._tid), ctypes.py_object(_RunTimeout))
            if self._stop.wait(self.REPEAT_S):
                return

    def __exit__(self, *exc_info):
        if self._mode is None:
            return False
        while True:         # a raise between these lines (the limit reached right now) only repeats them
            try:
                self._disarm()
                return False
            except _RunTimeout:
                continue

    def _disarm(self):
        if self._mode == "alarm":
            self.armed = False
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._old_handler if self._old_handler is not None else signal.SIG_DFL)
            left, interval = self._old_timer
            if left > 0:        # a timer of the caller's own: give it back what remains of it
                signal.setitimer(signal.ITIMER_REAL, max(left - (time.monotonic() - self._t0), 1e-6), interval)
        else:
            import ctypes
            with self._guard:
                self.armed = False
                # an exception set for this thread but not yet raised is withdrawn
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self._tid), None)
            self._stop.set()
        self._mode = None


def _base_row(run: dict) -> dict:
    cfg = run["config"]
    row = {"run_id": run["run_id"], "status": "ok", "error": None, "config_json": canonical_json(cfg)}
    row.update(cfg)
    if "nominal" in cfg:                # the drawn robot keys' nominal values: one JSON column
        row["nominal"] = canonical_json(cfg["nominal"])
    return row


def failed_result(run: dict, error: str, **extra) -> dict:
    """The result of a run that failed outside :func:`run_one` (its worker died, its batch was lost): its row
    holds the configuration, status "failed" and ``error``; ``extra`` goes into the result (e.g. ``lost``)."""
    row = _base_row(run)
    row.update(status="failed", error=error)
    return {"run_id": run["run_id"], "row": row, "trace": None, **extra}


def timeout_text(timeout: float) -> str:
    return f"TimeoutError: timed out after {timeout:g} s (--timeout)"


def run_one(run: dict, traces: bool = True, compress: bool = False, timeout: float | None = None) -> dict:
    """Run one configuration; never raises for a failing run (it is returned as failed).

    Whatever the run's code raises fails the run, ``SystemExit`` included; so does a run that passes
    ``timeout`` seconds of wall-clock time (None: no limit). Only a KeyboardInterrupt that can be the
    user's Ctrl-C (the main thread of a process that is not a worker) goes through.

    Returns ``{"run_id", "row", "trace"}``: the table row (configuration,
    status, error, metrics, wall time) and the trace as .npz bytes (or None).
    """
    from ..store import trace_to_npz_bytes
    cfg = run["config"]
    row = _base_row(run)
    t_start = time.perf_counter()
    data = None
    pkey = ckey = None
    error = exc_seen = None
    deadline = _Deadline(timeout)
    mj = sys.modules.get("mujoco")
    callback = mj.get_mjcb_control() if mj is not None else None
    caught = warnings.catch_warnings(record=True)
    seen = caught.__enter__()
    warnings.simplefilter("always")
    try:
        try:
            with deadline:
                rd = RunDef.from_keys(cfg, checked=True)
                plant, pkey = _plant_for(rd)
                ctrls, ckey = _controllers_for(rd)
                row["controller_params_json"] = json.dumps(jsonable(controller_params(ctrls)), sort_keys=True,
                                                           default=str, allow_nan=False)
                tr = simulate(rd, plant=plant, controllers=ctrls)
                tr.meta.update({"run_id": run["run_id"], "config": cfg})
                row.update(trace_metrics(tr, rd))
                if "design" in tr.meta:
                    row["design_K"], row["design_tau"] = tr.meta["design"]["K"], tr.meta["design"]["tau"]
                row["ctrl_step_us_median"] = float(np.median(tr.step_us) / 2)
                if traces:
                    data = trace_to_npz_bytes(tr, compress=compress)
        finally:
            caught.__exit__(None, None, None)
        if deadline.fired:          # the run's code swallowed the limit's exception and went on
            raise _RunTimeout
    except BaseException as exc:  # noqa: BLE001 - whatever the run raised fails it, but a user's Ctrl-C
        if isinstance(exc, KeyboardInterrupt) and _ctrl_c_possible():
            raise
        exc_seen = exc
        if deadline.fired:          # the limit, whatever became of its exception on the way out
            error = timeout_text(timeout)
        elif isinstance(exc, Exception):    # the run failed (diverged, bad tuning, ...): store it as such
            error = _one_line(exc)
        else:                       # SystemExit, GeneratorExit, KeyboardInterrupt in a worker: outside code
            error = _raised_by(exc, cfg)
    recycle = False
    if error is not None:
        # Cut short from outside (the limit, an exit): the process may hold a half-imported module or a
        # half-updated cache; a worker process is replaced after such a run (child_main).
        recycle = deadline.fired or not isinstance(exc_seen, Exception)
        for k in (*METRIC_NAMES, "design_K", "design_tau", "ctrl_step_us_median"):
            row.pop(k, None)        # no metrics of a run that did not finish
        row["status"] = "failed"
        row["error"] = error
        data = None
        if mj is not None and mj.get_mjcb_control() is not callback:
            mj.set_mjcb_control(callback)       # the run's own, left by a raise that cut its clean-up short
        # A plant or controller left mid-failure is not reused.
        if pkey is not None:
            _plants.pop(pkey, None)
        if ckey is not None:
            _ctrls.pop(ckey, None)
    if seen:   # Python warnings of the run (e.g. MuJoCo's at compile time) go to the row, not the terminal
        row["warnings"] = " | ".join(dict.fromkeys(" ".join(str(w.message).split()) for w in seen))
    row["wall_s"] = time.perf_counter() - t_start
    return {"run_id": run["run_id"], "row": row, "trace": data, **({"recycle": True} if recycle else {})}


def warm() -> None:
    """Import what runs import on first use (python-control pulls in matplotlib: seconds on a busy machine), so
    that a run's time limit does not count it, and a limit reached does not leave a module half-imported."""
    import control  # noqa: F401
    import controllers  # noqa: F401
    import mujoco  # noqa: F401

    from .. import loop, metrics, plants  # noqa: F401
    from ..run import simulate as _simulate  # noqa: F401


def run_batch(runs: list[dict], traces: bool = True, compress: bool = False, timeout: float | None = None) -> list[dict]:
    """Run a batch of configurations in order, in this process (the inline executor's task)."""
    with _LOCK:
        if timeout is not None:
            warm()
        return [run_one(r, traces, compress, timeout) for r in runs]


# -- worker processes -------------------------------------------------------------------------------
#: Marks a worker process's command line (``ps``, ``/proc/PID/cmdline``).
CHILD_MARK = "wmr_sim.sweep.worker"
#: Seconds a run may go on past its limit before its worker process is killed (code that ignores SIGALRM).
HARD_GRACE_S = 5.0
#: Seconds a worker process may take to start (import numpy, MuJoCo, the controllers) before it is given up.
START_TIMEOUT_S = 300.0
#: Seconds a worker process waits for a batch before it ends (it says so first; the next batch starts another).
IDLE_EXIT_S = 60.0
_STOPS = (signal.SIGINT, signal.SIGTERM)


class WorkerStartError(ExecutorError):
    """A worker process that exits before it is ready (a broken environment, not a run)."""


@contextlib.contextmanager
def signals_held():
    """SIGINT and SIGTERM blocked in this thread: a process started here inherits the mask, so a Ctrl-C or a
    SIGTERM to the process group before its initialisation ignores them cannot kill it (it ignores them, which
    discards a pending one, then unblocks them). The process's handlers stay: a signal meanwhile reaches
    another thread or, in the main thread, is handled when this block ends; never lost."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, set(_STOPS))
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _death_text(code: int | None) -> str:
    if code is None:
        return "no exit status"
    if code < 0:
        try:
            return f"signal {-code}, {signal.Signals(-code).name}"
        except ValueError:
            return f"signal {-code}"
    return f"exit code {code}"


class _Closed(Exception):
    """The executor closed a worker process while a batch ran (a stop at once): the batch is abandoned."""


class Child:
    """One worker process at a time for the batches of one thread; restarted when it dies.

    :meth:`run_batch` sends a batch over a pipe and receives each run's result as it finishes. A worker
    process that dies fails the run it was running (``lost=True``, the cause in its error) and the rest of the
    batch goes to a new process; a run that goes :data:`HARD_GRACE_S` past its limit without stopping (its
    code blocks SIGALRM or sits in C) has its process killed and fails as timed out.
    """

    def __init__(self, idle_exit_s: float = IDLE_EXIT_S):
        self.idle_exit_s = idle_exit_s
        self.proc = None
        self._out = self._in = None
        self.closing = False
        self.deaths = 0
        self.restarts = 0

    def _start(self) -> None:
        from multiprocessing.connection import Connection
        r1, w1 = os.pipe()          # parent -> worker
        r2, w2 = os.pipe()          # worker -> parent
        code = f"import {CHILD_MARK} as w; w.child_main()"
        args = [sys.executable, "-c", code, str(os.getpid()), str(r1), str(w2), json.dumps(sys.path),
                repr(float(self.idle_exit_s))]
        try:
            with signals_held():
                self.proc = subprocess.Popen(args, pass_fds=(r1, w2), stdin=subprocess.DEVNULL, close_fds=True)
        except OSError as exc:
            for fd in (r1, w1, r2, w2):
                os.close(fd)
            raise ExecutorError(f"cannot start a worker process: {exc.strerror or exc}") from None
        os.close(r1)
        os.close(w2)
        self._out = Connection(w1, readable=False)
        self._in = Connection(r2, writable=False)
        self._ready = False
        if self.closing:                # closed at once while this process was being started
            self.proc.kill()
            self._reap()
            raise _Closed

    def _recv(self, wait: float | None):
        """The next message, None on time-out; EOFError when the process is gone."""
        if not self._in.poll(wait):
            return None
        return self._in.recv()

    def _reap(self) -> int | None:
        """Wait for the process that closed its pipe; kill it if it lingers. Its exit status."""
        p, self.proc = self.proc, None
        for c in (self._out, self._in):
            with contextlib.suppress(OSError, AttributeError):
                c.close()
        if p is None:
            return None
        try:
            return p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            p.kill()
            return p.wait()

    def run_batch(self, runs: list[dict], traces: bool, compress: bool, timeout: float | None) -> list[dict]:
        results: list[dict] = []
        rest = list(runs)
        while rest:
            if self.closing:
                raise _Closed
            if self.proc is None:
                self._start()
            try:
                self._out.send((rest, traces, compress, timeout))
            except OSError:             # it died idle, before this batch: nothing of it ran; start another
                code = self._reap()
                self.restarts += 1
                if self.closing:
                    raise _Closed from None
                if self.restarts > 3:
                    raise WorkerStartError(f"worker processes keep dying before they run anything "
                                           f"({_death_text(code)})") from None
                continue
            try:
                while not self._ready:
                    msg = self._recv(START_TIMEOUT_S)
                    if msg is None:
                        self.proc.kill()
                        self._reap()
                        raise WorkerStartError(f"a worker process did not start within {START_TIMEOUT_S:g} s")
                    self._ready = msg == ("ready",)
                while rest:
                    msg = self._recv(None if timeout is None else timeout + HARD_GRACE_S)
                    if msg == ("bye",):         # it ended idle before it read this batch: another one runs it
                        self._reap()
                        break
                    if msg is None:             # past its limit and not stopping: kill the process
                        self.proc.kill()
                        self._reap()
                        results.append(failed_result(rest.pop(0), timeout_text(timeout) + (
                            f"; it did not stop within {HARD_GRACE_S:g} s more, so its worker process was killed")))
                        break
                    rest.pop(0)
                    self.restarts = 0
                    if msg.pop("recycle", False):      # the process ends after this run: start another
                        self._reap()
                        results.append(msg)
                        break
                    results.append(msg)
            except (EOFError, OSError):
                ready = self._ready
                code = self._reap()
                if self.closing:
                    raise _Closed from None
                if not ready:
                    raise WorkerStartError(f"a worker process exited while starting ({_death_text(code)}); "
                                           f"see its messages above on stderr") from None
                self.deaths += 1
                results.append(failed_result(rest.pop(0), f"WorkerDied: worker process died ({_death_text(code)}) "
                                                          f"while running this run", lost=True))
        return results

    def close(self, abort: bool = False) -> None:
        """Stop the process: at once (``abort``, a batch may be running: its thread sees it closed), or by
        closing its pipe, which ends it after its current batch (it is idle when this is called)."""
        if abort:
            self.closing = True         # a thread starting a process now kills it (_start)
        p = self.proc
        if p is None:
            return
        if abort:
            with contextlib.suppress(OSError):
                p.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=5)
            return
        with contextlib.suppress(OSError):
            self._out.close()
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        with contextlib.suppress(OSError):
            self._in.close()
        self.proc = None


_local = threading.local()
_children: list = []
_children_lock = threading.Lock()


def thread_child() -> Child:
    """This thread's :class:`Child` (made on first use, registered for :func:`close_children`)."""
    c = getattr(_local, "child", None)
    if c is None:
        c = _local.child = Child()
        with _children_lock:
            _children.append(c)
    return c


def close_children(abort: bool = False) -> None:
    with _children_lock:
        cs = list(_children)
    for c in cs:
        with contextlib.suppress(Exception):
            c.close(abort)


def run_batch_isolated(runs: list[dict], traces: bool = True, compress: bool = False,
                       timeout: float | None = None) -> list[dict]:
    """Run a batch in this thread's worker process (a dask worker's task): what a run's code does to its
    process (``os._exit``, a signal, a hang past ``timeout``) fails that run and leaves this process alive."""
    return thread_child().run_batch(runs, traces, compress, timeout)


def _die_with_parent(ppid: int) -> None:
    """End this process when its parent dies, even by SIGKILL: PR_SET_PDEATHSIG on Linux (at once) and a
    thread comparing ``os.getppid()`` with the parent's pid twice a second (everywhere)."""
    if sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):
            import ctypes
            ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)   # PR_SET_PDEATHSIG = 1
    if os.getppid() != ppid:        # the parent died before the line above
        os._exit(1)

    def watch():
        while True:
            time.sleep(0.5)
            if os.getppid() != ppid:
                os._exit(1)
    threading.Thread(target=watch, name="wmr-sim-parent-watch", daemon=True).start()


def child_main() -> None:
    """A worker process (command line from :class:`Child`): receive batches, send each run's result."""
    global _IN_CHILD
    ppid, rfd, wfd, path = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), json.loads(sys.argv[4])
    idle_exit_s = float(sys.argv[5])
    for s in _STOPS:            # the parent decides when to stop: a Ctrl-C or SIGTERM of the group is its
        signal.signal(s, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, set(_STOPS))   # held by signals_held in the parent
    _die_with_parent(ppid)
    sys.stdout.flush()
    os.dup2(2, 1)               # whatever the run's code prints (Python or C) goes to stderr
    sys.stdout = sys.stderr
    sys.path[:] = path
    _IN_CHILD = True
    from multiprocessing.connection import Connection
    for fd in (rfd, wfd):
        os.set_inheritable(fd, False)
    conn_in, conn_out = Connection(rfd, writable=False), Connection(wfd, readable=False)
    warm()
    try:
        conn_out.send(("ready",))
        while True:
            if not conn_in.poll(idle_exit_s):   # nobody needs it now (a joined dask cluster between sweeps)
                conn_out.send(("bye",))
                return
            try:
                msg = conn_in.recv()
            except EOFError:
                return
            runs, traces, compress, timeout = msg
            for r in runs:
                res = run_one(r, traces, compress, timeout)
                conn_out.send(res)
                if res.get("recycle"):      # cut short from outside: a fresh process for the rest
                    return
    except (BrokenPipeError, ConnectionResetError):
        return
