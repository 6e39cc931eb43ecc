"""Misbehaving outside controllers, each breaking the contract of docs/controllers.md one way.

Used by tests/test_outside_code.py through ``--controller badlaws:NAME`` (this folder on sys.path). Each
class is otherwise a valid law (preview 1, zero output): what it does wrong is the only reason its run fails.
"""
from __future__ import annotations

import os
import signal
import sys
import time


class Zero:
    """A valid law: 0 V whatever the error."""

    preview = 1

    def __init__(self, model=None, **params):
        self._params = dict(params)

    def reset(self, y0=0.0, u0=0.0):
        pass

    def step(self, y, r_preview):
        return 0.0


class Exit(Zero):
    """``sys.exit(0)`` in step."""

    def step(self, y, r_preview):
        sys.exit(0)


class Exit3(Zero):
    """``sys.exit(3)`` in step."""

    def step(self, y, r_preview):
        sys.exit(3)


class OsExit(Zero):
    """``os._exit(0)`` in step: the process ends at once, nothing after it runs."""

    def step(self, y, r_preview):
        os._exit(0)


class Killed(Zero):
    """Kills its own process with SIGKILL in step."""

    def step(self, y, r_preview):
        os.kill(os.getpid(), signal.SIGKILL)


class ExitInReset(Zero):
    """``sys.exit(0)`` in reset."""

    def reset(self, y0=0.0, u0=0.0):
        sys.exit(0)


class ExitInConstructor(Zero):
    """``sys.exit(0)`` in the constructor."""

    def __init__(self, model=None, **params):
        sys.exit(0)


class OsExitInConstructor(Zero):
    """``os._exit(0)`` in the constructor."""

    def __init__(self, model=None, **params):
        os._exit(0)


class MyBase(BaseException):
    """A BaseException that is not an Exception."""


class RaisesBase(Zero):
    """Raises a BaseException subclass of its own in step."""

    def step(self, y, r_preview):
        raise MyBase("not an Exception")


class Raises(Zero):
    """Raises ValueError in step, on the 11th sample."""

    def reset(self, y0=0.0, u0=0.0):
        self.k = 0

    def step(self, y, r_preview):
        self.k += 1
        if self.k > 10:
            raise ValueError("gain table exhausted")
        return 0.0


class NotNumber(Zero):
    """Returns a string from step."""

    def step(self, y, r_preview):
        return "1.0"


class NoneOut(Zero):
    """Returns None from step."""

    def step(self, y, r_preview):
        return None


class NanOut(Zero):
    """Returns nan from step."""

    def step(self, y, r_preview):
        return float("nan")


class BadFallbacks(Zero):
    """``fallbacks`` is not an int."""

    fallbacks = "many"


class NegativeFallbacks(Zero):
    """``fallbacks`` is a negative int."""

    fallbacks = -1


class BadParams(Zero):
    """``params`` is not a dict."""

    params = [1, 2, 3]


class Printer(Zero):
    """Prints in its constructor, reset and step (at Python and at file-descriptor level)."""

    def __init__(self, model=None, **params):
        super().__init__(model, **params)
        print("Printer: built")

    def reset(self, y0=0.0, u0=0.0):
        print("Printer: reset")
        os.write(1, b"Printer: fd 1\n")

    def step(self, y, r_preview):
        print("Printer: step")
        return 0.0


class Sleeper(Zero):
    """Sleeps ``seconds`` (default 3600) in every step."""

    def __init__(self, model=None, seconds=3600.0):
        self.seconds = float(seconds)

    def step(self, y, r_preview):
        time.sleep(self.seconds)
        return 0.0


class Stubborn(Zero):
    """Sleeps in step and swallows whatever interrupts it (its time limit too): only a kill stops it."""

    def step(self, y, r_preview):
        while True:
            try:
                time.sleep(3600)
            except BaseException:           # noqa: BLE001 - the misbehaviour under test
                pass


class ExitMimo(Zero):
    """A coupled law that calls ``sys.exit(0)`` in step2."""

    mimo = True

    def step2(self, yl, yr, rl, rr):
        sys.exit(0)


class BadPairMimo(Zero):
    """A coupled law whose step2 returns one number instead of a pair."""

    mimo = True

    def step2(self, yl, yr, rl, rr):
        return 0.0
