"""The boundary around outside code: a controller that is not built in, and the time limit of a run.

An outside controller's calls go through :class:`OutsideController`, which turns anything it raises
(``SystemExit`` and every other ``BaseException`` but ``KeyboardInterrupt`` included) and any value the
contract forbids (a step output that is not a finite number, ``fallbacks`` that is not an int >= 0,
``params`` that is not a dict) into :class:`~wmr_sim.errors.RunFailed` naming the controller and the cause;
what it prints goes to stderr (:func:`stdout_to_stderr`). Under :func:`run_guard` (the command line's
``run``, ``table4`` and ``check``) a run may have a wall-clock limit (:func:`time_limit`), and an outside
controller's run goes to a child process (fork) that returns the trace by a pipe (:func:`in_child`), so
that a controller calling ``os._exit`` or killed ends its run, not the command.
:func:`wmr_sim.run.simulate` is where a run crosses it.
"""
from __future__ import annotations

import contextlib
import contextvars
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, RunFailed
from ..files import quote

__all__ = ["TimeUp", "OutsideController", "guard", "run_guard", "current_guard", "time_limit", "check_timeout",
           "TIMEOUT_MAX_S", "can_fork", "in_child", "stdout_to_stderr", "RunFailed"]


class TimeUp(BaseException):
    """Raised in a run past its wall-clock limit (:func:`time_limit`, and the sweep workers' own deadline): a
    BaseException so that no ``except Exception`` holds it up, and let through by :class:`OutsideController`."""


#: What the boundary lets through unchanged: a Ctrl-C and the time limit's alarm.
_PASS = (KeyboardInterrupt, TimeUp)
_NUMBER = (int, float, np.integer, np.floating)


def _cause(exc: BaseException) -> str:
    """An exception as a message quotes it: ``SystemExit(0)``, ``ValueError('...')`` (cut to 200 characters)."""
    text = " ".join(repr(exc).split())
    return text if len(text) <= 200 else text[:199] + "\u2026"


class OutsideController:
    """An outside controller (not built in) behind the contract of ``docs/controllers.md``.

    Calls ``reset``, ``step`` / ``step2`` and reads ``fallbacks`` and ``params`` of the wrapped instance;
    whatever these raise (``SystemExit``, any ``BaseException`` but ``KeyboardInterrupt``), a step output
    that is not a finite number (a pair of them for ``step2``), ``fallbacks`` that is not an int >= 0 and
    ``params`` that is neither a dict nor absent become :class:`RunFailed` naming the controller and the
    cause. Other attributes are read from the instance.
    """

    def __init__(self, name: str, law):
        self._law = law
        self._name = name
        self._k = 0
        try:
            self.preview = int(law.preview)
            self.mimo = bool(getattr(law, "mimo", False))
            ts = getattr(law, "ts", None)
        except _PASS:
            raise
        except BaseException as exc:  # noqa: BLE001 - outside code
            from controllers.errors import ControllerError
            raise ControllerError(f"controller {name!r}: reading preview, mimo or ts raised {_cause(exc)}") from None
        if ts is not None:
            self.ts = ts

    def __getattr__(self, attr):
        law = self.__dict__.get("_law")
        if law is None:
            raise AttributeError(attr)
        return getattr(law, attr)

    def _failed(self, cause: str) -> RunFailed:
        return RunFailed(f"controller {self._name!r} ended the run: {cause}")

    def _time(self) -> str:
        return f"at t = {self._k * float(getattr(self, 'ts', 0.01)):.2f} s"

    def reset(self, y0=0.0, u0=0.0):
        self._k = 0
        try:
            self._law.reset(y0, u0)
        except _PASS:
            raise
        except BaseException as exc:  # noqa: BLE001 - outside code
            raise self._failed(f"{_cause(exc)} in reset") from None

    def _voltage(self, u, method: str) -> float:
        if isinstance(u, bool) or not isinstance(u, _NUMBER):
            raise self._failed(f"{method} returned {quote(u)} ({type(u).__name__}) {self._time()}; expected a "
                               f"finite voltage (a float); nothing was sent to the motors")
        f = float(u)
        if not math.isfinite(f):
            raise self._failed(f"{method} returned {f!r} {self._time()}; expected a finite voltage; nothing was "
                               f"sent to the motors")
        return f

    def step(self, y, r_preview):
        try:
            u = self._law.step(y, r_preview)
        except _PASS:
            raise
        except BaseException as exc:  # noqa: BLE001 - outside code
            raise self._failed(f"{_cause(exc)} in step {self._time()}") from None
        if type(u) is not float or u - u != 0.0:     # the common case, a finite float, at once
            u = self._voltage(u, "step")
        self._k += 1
        return u

    def step2(self, y_left, y_right, r_left, r_right):
        try:
            out = self._law.step2(y_left, y_right, r_left, r_right)
        except _PASS:
            raise
        except BaseException as exc:  # noqa: BLE001 - outside code
            raise self._failed(f"{_cause(exc)} in step2 {self._time()}") from None
        try:
            ul, ur = out
        except Exception:
            raise self._failed(f"step2 returned {quote(out)} ({type(out).__name__}) {self._time()}; expected a "
                               f"pair of voltages (u_left, u_right)") from None
        ul, ur = self._voltage(ul, "step2"), self._voltage(ur, "step2")
        self._k += 1
        return ul, ur

    def _read(self, attr: str):
        try:
            return getattr(self._law, attr, None)
        except _PASS:
            raise
        except BaseException as exc:  # noqa: BLE001 - outside code
            raise self._failed(f"{_cause(exc)} reading {attr}") from None

    @property
    def fallbacks(self) -> int:
        n = self._read("fallbacks")
        if n is None:
            return 0
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise self._failed(f"its fallbacks is {quote(n)} ({type(n).__name__}); expected an int >= 0 (the "
                               f"samples at which the law fell back to a simpler one)")
        return int(n)

    @property
    def params(self):
        p = self._read("params")
        if p is not None and not isinstance(p, dict):
            raise self._failed(f"its params is {quote(p)} ({type(p).__name__}); expected a dict of the effective "
                               f"tuning (or no params attribute)")
        return p


def guard(name: str, loop):
    """An outside controller's loop (one coupled law, or one law per wheel) behind :class:`OutsideController`
    (already guarded laws are kept)."""
    if isinstance(loop, OutsideController):
        return loop
    if getattr(loop, "mimo", False):
        return OutsideController(name, loop)
    return [c if isinstance(c, OutsideController) else OutsideController(name, c) for c in loop]


#: A run's wall-clock limit at most [s] (``--timeout``, a check's ``timeout``): a day.
TIMEOUT_MAX_S = 86400.0


def check_timeout(value, where: str = "--timeout"):
    """A time limit [s]: None, or a finite number in (0, :data:`TIMEOUT_MAX_S`]; ConfigError naming ``where``."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value <= TIMEOUT_MAX_S):
        raise ConfigError(f"{where}: expected a time limit in (0, {TIMEOUT_MAX_S:g}] s (a day at most), "
                          f"got {quote(value)}")
    return float(value)


@contextlib.contextmanager
def time_limit(seconds: float | None, what: str):
    """Raise :class:`RunFailed` ("``what``: timed out after S s") when the block runs longer
    than ``seconds`` of wall-clock time (None: no limit).

    A SIGALRM timer (``signal.setitimer``) whose handler raises a private exception: in the main thread only
    (elsewhere, and where there is no SIGALRM, the block runs without a limit). Nested limits: a sooner outer
    limit holds as it is; a later one is re-armed for what is left of it afterwards.
    """
    if (seconds is None or not hasattr(signal, "setitimer")
            or threading.current_thread() is not threading.main_thread()):
        yield
        return
    outer = signal.getitimer(signal.ITIMER_REAL)[0]
    if outer and outer <= seconds:
        yield
        return
    token = object()
    armed = [True]

    def on_alarm(signum, frame):
        if armed[0]:
            armed[0] = False
            raise TimeUp(token)

    t0 = time.monotonic()
    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    except TimeUp as exc:
        if exc.args and exc.args[0] is token:
            raise RunFailed(f"{what}: timed out after {seconds:g} s (--timeout)") from None
        raise
    finally:
        armed[0] = False
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if outer:
            signal.setitimer(signal.ITIMER_REAL, max(outer - (time.monotonic() - t0), 1e-6))


@dataclass(frozen=True)
class _Guard:
    timeout: float | None = None
    isolate: bool = False


_GUARD: contextvars.ContextVar = contextvars.ContextVar("wmr_sim_run_guard", default=_Guard())


@contextlib.contextmanager
def run_guard(*, timeout: float | None = None, isolate: bool = True):
    """Every :func:`simulate` inside: at most ``timeout`` seconds of wall-clock time a run (None: no limit),
    and, with ``isolate``, an outside controller's run in a child process (:func:`simulate`)."""
    token = _GUARD.set(_Guard(check_timeout(timeout, "timeout"), bool(isolate)))
    try:
        yield
    finally:
        _GUARD.reset(token)


def can_fork() -> bool:
    import multiprocessing as mp
    return sys.platform != "darwin" and "fork" in mp.get_all_start_methods()


def _exit_text(code) -> str:
    if code is None:
        return "it did not end and was killed"
    if code < 0:
        try:
            return f"killed by signal {-code} ({signal.Signals(-code).name})"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def _die_with_parent(parent: int) -> None:
    """The child is killed when the parent process dies (Linux); it ends at once if that already happened."""
    try:
        import ctypes
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)          # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001 - not Linux: the parent kills it when it can
        pass
    if os.getppid() != parent:
        os._exit(1)


def _child_main(conn, fn, what: str, timeout, parent: int) -> None:
    """The child's side of :func:`_in_child`: run ``fn`` under the time limit, send back its result or its
    exception (pickled), and what it warned."""
    import pickle
    import warnings
    _die_with_parent(parent)
    with contextlib.suppress(OSError):
        os.dup2(2, 1)                        # what outside code writes to fd 1 goes to stderr
    sys.stdout = sys.stderr
    _GUARD.set(_Guard())                     # already isolated; the time limit is this process's
    with warnings.catch_warnings(record=True) as seen:
        try:
            with time_limit(timeout, what):
                result = ("ok", fn())
        except KeyboardInterrupt:
            result = ("err", KeyboardInterrupt())      # the parent stops as for its own Ctrl-C
        except BaseException as exc:  # noqa: BLE001 - handed to the parent
            result = ("err", exc)
    warned = [(str(w.message), w.category if isinstance(w.category, type) else UserWarning) for w in seen]
    try:
        data = pickle.dumps((*result, warned), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception as exc:  # noqa: BLE001
        data = pickle.dumps(("err", RunFailed(f"{what}: its result could not be sent back ({_cause(exc)})"), []))
    try:
        conn.send_bytes(data)
        conn.close()
    except OSError:
        os._exit(1)


def in_child(fn, what: str, timeout: float | None):
    """``fn()`` run in a child process (fork), its result returned (or its exception raised) here.

    :class:`RunFailed` when the child ends without a result (``os._exit``, killed: its exit code or signal
    named) or outlives its time limit by more than a grace of max(1 s, 10 %) (it is then killed).
    """
    import multiprocessing as mp
    import pickle
    import warnings
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    proc = ctx.Process(target=_child_main, args=(send, fn, what, timeout, os.getpid()), name="wmr-sim run")
    proc.start()
    send.close()
    try:
        limit = None if timeout is None else timeout + max(1.0, 0.1 * timeout)
        if not recv.poll(limit):
            proc.kill()
            raise RunFailed(f"{what}: timed out after {timeout:g} s (--timeout); its process did not stop by "
                            f"itself and was killed")
        try:
            data = recv.recv_bytes()
        except (EOFError, OSError):
            proc.join(5.0)
            raise RunFailed(f"{what}: the run's process ended without a result: {_exit_text(proc.exitcode)}") \
                from None
    finally:
        recv.close()
        if proc.is_alive():
            proc.kill()
        proc.join()
    try:
        kind, payload, warned = pickle.loads(data)
    except Exception as exc:  # noqa: BLE001 - e.g. an outside exception class that does not unpickle
        raise RunFailed(f"{what}: its result could not be read back ({_cause(exc)})") from None
    for message, category in warned:
        warnings.warn(message, category, stacklevel=2)
    if kind == "err":
        raise payload
    return payload




@contextlib.contextmanager
def stdout_to_stderr():
    """What is written to stdout inside goes to stderr: ``sys.stdout``, and file descriptor 1 (a C library's
    or a subprocess's output) where it can be swapped; both restored after."""
    with contextlib.suppress(Exception):
        sys.stdout.flush()
    saved = None
    try:
        saved = os.dup(1)
        os.dup2(2, 1)
    except OSError:
        if saved is not None:
            os.close(saved)
            saved = None
    try:
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        if saved is not None:
            with contextlib.suppress(Exception):
                sys.stderr.flush()
            os.dup2(saved, 1)
            os.close(saved)


def current_guard():
    """The :func:`run_guard` in force (its ``timeout`` and ``isolate``; none and False outside one)."""
    return _GUARD.get()
