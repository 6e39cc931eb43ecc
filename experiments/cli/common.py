"""What the subcommands share: the one-line argparse, ``--param``/``--set`` and the JSON output."""
from __future__ import annotations

import argparse
import json

from wmr_sim.store import jsonable

__all__ = ["Parser", "UsageError", "print_json", "add_controller_options", "one_line", "add_robot_option", "robot_keys"]


def one_line(text: str) -> str:
    """``text`` folded to one line (a message must never spill over several)."""
    return " ".join(str(text).split())


class UsageError(Exception):
    pass


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2)."""

    def error(self, message):  # noqa: D401
        raise UsageError(f"{self.prog}: {message}")


def print_json(obj) -> None:
    """One JSON object on stdout (numpy converted, nan -> null: strict JSON)."""
    print(json.dumps(jsonable(obj), allow_nan=False))


def add_controller_options(s, default: str | None = "gpc") -> None:
    s.add_argument("--controller", default=default, metavar="NAME|MODULE:CLASS",
                   help="pid, gpc, lqmpc, lqmpc-mimo (one coupled LQ-MPC of both wheels), an installed "
                        "plug-in (entry point group wmr_sim.controllers) or an outside class 'module:Class' "
                        "importable from sys.path / PYTHONPATH (docs/controllers.md)")
    s.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="tuning by the paper's names (pid: kp tau_i tau_d n; gpc: ny nu na lam; "
                        "lqmpc: r nc na; all: constrained umax); repeatable; short for --set CONTROLLER.NAME=VALUE")


def add_robot_option(s) -> None:
    s.add_argument("--robot", metavar="FILE", default=None,
                   help="a robot profile: a TOML file of the robot's run keys (plant.mjcf, motor.*, friction.*, "
                        "odometer.*, ...; paths relative to the file); --set keys override it (README 'Your own robot')")


def robot_keys(a) -> dict:
    """The run keys of ``--robot FILE`` (empty without it)."""
    if getattr(a, "robot", None) is None:
        return {}
    from wmr_sim.run.profile import load_profile
    return load_profile(a.robot)
