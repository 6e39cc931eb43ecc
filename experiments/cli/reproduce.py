"""``wmr-sim reproduce``: every experiment of the paper on the MuJoCo robot, one report (the main job)."""
from __future__ import annotations

__all__ = ["add_parser", "cmd_reproduce"]


def cmd_reproduce(a) -> int:
    from experiments.reproduce import reproduce
    reproduce(a.out, rrd=not a.no_rrd)
    return 0


def add_parser(sub) -> None:
    s = sub.add_parser("reproduce", help="run every experiment and write the report (the main job)")
    s.add_argument("--out", default="out", help="output folder (default ./out)")
    s.add_argument("--no-rrd", action="store_true", help="skip the rerun recordings")
    s.set_defaults(func=cmd_reproduce)
