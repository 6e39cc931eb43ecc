"""Command-line interface: ``wmr-sim {identify,run,table4,reproduce}``.

Any error of the project (an invalid model, tuning, set point, option) is
printed as one line on stderr and the exit code is 2; there is no traceback.
"""
from __future__ import annotations

import argparse
import json
import sys

from .errors import WmrSimError

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit 2)."""

    def error(self, message):  # noqa: D401
        raise _UsageError(f"{self.prog}: {message}")


class _UsageError(Exception):
    pass


def _params(items: list[str] | None) -> dict:
    out = {}
    for item in items or []:
        if "=" not in item:
            raise _UsageError(f"--param: expected NAME=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def _plant(name: str, timestep: float | None, actuation: str = "callback"):
    from .plants import LinearPlant, MujocoPlant
    if name == "linear":
        return LinearPlant() if timestep is None else LinearPlant(timestep=timestep)
    return MujocoPlant(timestep=timestep, actuation=actuation)


def cmd_identify(a) -> int:
    from .identify import identify
    r = identify(timestep=a.timestep, hold=a.hold)
    d = r.as_dict()
    if a.json:
        print(json.dumps(d))
        return 0
    print(f"Identification on the MuJoCo robot (1 V steps 0-12 V, 50 Hz, timestep {r.timestep * 1e3:g} ms)")
    print(f"{'wheel':6} {'step [V]':>10} {'dU eff [V]':>10} {'K [rad/s/V]':>12} {'tau [s]':>9}")
    for s in d["per_step"]:
        print(f"{s['wheel']:6} {s['u_from_v']:4.0f}->{s['u_to_v']:<4.0f} {s['du_effective_v']:10.2f} "
              f"{s['K']:12.4f} {s['tau']:9.4f}")
    print(f"mean K   = {r.K:.4f} rad/s/V  (paper 1.715; {d['K_error_pct']:+.2f} %)")
    print(f"mean tau = {r.tau:.4f} s      (paper 0.09;  {d['tau_error_pct']:+.2f} %)")
    print(f"wheel slip over the run (true wheel vs odometer): {r.slip_pct:.3f} %")
    return 0


def cmd_run(a) -> int:
    import numpy as np

    import controllers

    from . import setpoints
    from .loop import run_closed_loop
    from .metrics import step_metrics

    params = _params(a.param)
    ctrls = controllers.build_loop(a.controller, params)
    first = ctrls if getattr(ctrls, "mimo", False) else ctrls[0]
    if a.setpoint == "step":
        r = setpoints.step(a.amplitude, a.t0, a.duration)
    else:
        r = setpoints.ramp(a.slope, a.t0, a.duration,
                           amplitude=a.amplitude if a.amplitude_given else None)
    plant = _plant(a.plant, a.timestep, a.actuation)
    tr = run_closed_loop(plant, ctrls, r, record_bodies=bool(a.rrd) and a.plant == "mujoco")
    metrics = {side: step_metrics(tr.t, tr.ref[:, j], tr.y[:, j], tr.u[:, j], a.t0)
               for j, side in enumerate(("left", "right"))}
    if a.plant == "mujoco":
        for j, side in enumerate(("left", "right")):
            metrics[side]["electrical_energy_j"] = float(tr.energy[-1, j])
            metrics[side]["final_error_counts"] = float(abs(tr.ref[-1, j] - tr.y[-1, j])
                                                        / plant.count_rad)
    out = {
        "controller": a.controller, "plant": a.plant, "params": first.params,
        "setpoint": {"kind": a.setpoint, "amplitude_rad": a.amplitude, "slope_rad_s": a.slope,
                     "t0_s": a.t0, "duration_s": a.duration},
        "metrics": metrics,
        "timing": {"controller_step_median_us": float(np.median(tr.step_us) / 2),
                   "controller_step_p99_us": float(np.percentile(tr.step_us, 99) / 2)},
        "fallbacks": int(tr.fallbacks.sum()),
    }
    if a.csv:
        from .store import write_csv
        write_csv(a.csv, tr)
    if a.rrd:
        from .recording import record_trace
        record_trace(a.rrd, tr, plant if a.plant == "mujoco" else None, name=f"{a.controller}-{a.plant}")
    if a.json:
        print(json.dumps(out))
        return 0
    print(f"{a.controller} on the {a.plant} plant, {a.setpoint} set point")
    print("params: " + ", ".join(f"{k}={v}" for k, v in out["params"].items()))
    keys = list(metrics["left"])
    print(f"{'metric':24} {'left':>12} {'right':>12}")
    for k in keys:
        print(f"{k:24} {metrics['left'][k]:12.4g} {metrics['right'][k]:12.4g}")
    t = out["timing"]
    print(f"controller step: median {t['controller_step_median_us']:.1f} us, "
          f"p99 {t['controller_step_p99_us']:.1f} us; QP fallbacks: {out['fallbacks']}")
    return 0


def cmd_table4(a) -> int:
    from experiments.table4 import format_table4, table4
    names = tuple(n.strip() for n in a.controllers.split(",") if n.strip())
    import controllers
    for n in names:
        controllers.defaults(n)          # unknown names: one-line error
    res = table4(a.plant, timestep=a.timestep, names=names)
    print(json.dumps(res) if a.json else format_table4(res))
    return 0


def cmd_reproduce(a) -> int:
    from experiments.reproduce import reproduce
    reproduce(a.out, rrd=not a.no_rrd)
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="wmr-sim", description="Wheeled-mobile-robot controller testbed on MuJoCo "
                                            "(Huynh, Verlinden, Vande Wouwer 2017).")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=_Parser)

    s = sub.add_parser("identify", help="identify K / (tau s + 1) from 1 V steps on the MuJoCo robot (Figs. 5-6)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--timestep", type=float, default=None, help="physics timestep [s] (default 0.001)")
    s.add_argument("--hold", type=float, default=1.0, help="duration of each voltage level [s]")
    s.set_defaults(func=cmd_identify)

    s = sub.add_parser("run", help="one closed-loop run with any tuning")
    s.add_argument("--plant", choices=["linear", "mujoco"], default="mujoco")
    s.add_argument("--controller", choices=["pid", "gpc", "lqmpc", "lqmpc-mimo"], default="gpc",
                   help="lqmpc-mimo: one coupled LQ-MPC for both wheels (beyond the paper)")
    s.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="tuning by the paper's names (pid: kp tau_i tau_d n; gpc: ny nu na lam; "
                        "lqmpc: r nc na; all: constrained umax); repeatable")
    s.add_argument("--setpoint", choices=["step", "ramp"], default="step")
    s.add_argument("--amplitude", type=float, default=None, help="step height [rad] (default 1)")
    s.add_argument("--slope", type=float, default=1.0, help="ramp slope [rad/s] (default 1)")
    s.add_argument("--t0", type=float, default=1.0, help="time of the set-point change [s] (default 1)")
    s.add_argument("--duration", type=float, default=4.0, help="run length [s] (default 4)")
    s.add_argument("--timestep", type=float, default=None, help="physics timestep [s]")
    s.add_argument("--actuation", choices=["callback", "native"], default="callback",
                   help="MuJoCo motor model: Python callback (reference) or native dcmotor (faster)")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.add_argument("--csv", metavar="PATH", help="write the trace as CSV")
    s.add_argument("--rrd", metavar="PATH", help="write a rerun recording")
    s.set_defaults(func=cmd_run)

    s = sub.add_parser("table4", help="Table 4: the three controllers on a 1 rad step, beside the paper")
    s.add_argument("--plant", choices=["linear", "mujoco"], default="linear")
    s.add_argument("--controllers", default="pid,gpc,lqmpc",
                   help="comma-separated, PID first (the reference); add lqmpc-mimo for the coupled law")
    s.add_argument("--timestep", type=float, default=None, help="physics timestep [s]")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=cmd_table4)

    s = sub.add_parser("reproduce", help="run every experiment and write the report (the main job)")
    s.add_argument("--out", default="out", help="output folder (default ./out)")
    s.add_argument("--no-rrd", action="store_true", help="skip the rerun recordings")
    s.set_defaults(func=cmd_reproduce)

    from .sweep import add_sweep_parser
    add_sweep_parser(sub)
    from .recording import add_replay_parser
    add_replay_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    from controllers.errors import ControllerError

    try:
        a = build_parser().parse_args(argv)
        if getattr(a, "cmd", None) == "run":
            a.amplitude_given = a.amplitude is not None
            if a.amplitude is None:
                a.amplitude = 1.0
        return a.func(a)
    except _UsageError as exc:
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
