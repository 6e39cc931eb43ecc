"""The command line, ``wmr-sim``: one module per subcommand, above the engine (:mod:`wmr_sim`).

Subcommands: ``identify``, ``run``, ``table4``, ``reproduce``, ``sweep``,
``check``, ``replay``. Any error a user's input can cause (an invalid model,
tuning, set point, option, spec or outside controller) is printed as one line
on stderr and the exit code is 2; there is no traceback.
"""
from __future__ import annotations

import os
import sys

from . import check, identify, replay, reproduce, run, sweep, table4
from .common import Parser, UsageError

__all__ = ["main", "build_parser"]

SUBCOMMANDS = (identify, run, table4, reproduce, sweep, check, replay)


def build_parser() -> Parser:
    p = Parser(prog="wmr-sim", description="Wheeled-mobile-robot controller testbed on MuJoCo "
                                           "(Huynh, Verlinden, Vande Wouwer 2017).")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=Parser)
    for mod in SUBCOMMANDS:
        mod.add_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    from controllers.errors import ControllerError
    from wmr_sim.errors import WmrSimError

    # Outside controllers given as module:Class are looked up on sys.path; a console script does not
    # have the working folder there, `python -m` does: add it (last) so both behave alike.
    if os.getcwd() not in sys.path and "" not in sys.path:
        sys.path.append(os.getcwd())
    try:
        a = build_parser().parse_args(argv)
        return a.func(a)
    except UsageError as exc:
        print(str(exc), file=sys.stderr)
        return 2
    except (WmrSimError, ControllerError) as exc:
        print(f"wmr-sim: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. piped into `head`
        return 0
    except KeyboardInterrupt:
        print("wmr-sim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
