"""Robustness of the paper's laws on the robot's hardware: a Monte-Carlo population and the delay.

Two studies on the MuJoCo robot, 1 rad step (Table 4), defined as sweep specs
(run keys of docs/sweeps.md, common random numbers) and run on the sweep
executors:

1. **Population.** PID, GPC, LQ-MPC (paper tuning) and the coupled LQ-MPC, each
   designed from the paper's model (Eq. 5) and from a model identified on the
   robot itself (``design.model = "identified"``), on the same N perturbed robots:
   mass x U(0.8, 1.2), gear friction and tyre friction x U(0.7, 1.3), armature x
   U(0.8, 1.2), a battery of U(11.8, 12.7) V open-circuit behind U(0.05, 0.3) ohm,
   each law with its PIC32 computation delay (``loop.delay = "pic32"``; the
   coupled law, never run on the PIC32, assumed to take LQ-MPC's 4 ms). For each Table 4
   metric: the paired distributions and the fraction of robots inside the
   reproduction's bands (rise within 0.08 s of the paper, overshoot <= 2 %, max
   input within 20 %, final error <= 2 counts).
2. **Delay.** The nominal robot with a computation delay from 0 to 9.9 ms (the
   10 ms period), with and without ``delay_comp``: overshoot and max |u| against
   the delay, and which law degrades first.

``reproduce`` runs a small population (:data:`SAMPLES_REPORT`); the full study
is the sweep ``experiments/sweeps/robustness.toml``.
"""
from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from wmr_sim.run.keys import PIC32_DELAY_S  # noqa: E402
from wmr_sim.store import jsonable  # noqa: E402
from wmr_sim.sweep import expand, parse_spec  # noqa: E402
from wmr_sim.sweep.runner import run_rows  # noqa: E402
from wmr_sim.sweep.spec import read_toml  # noqa: E402
from wmr_sim.run import TS  # noqa: E402

from .figures import _save, _style  # noqa: E402
from .paper import BANDS_MUJOCO, CONTROLLER_LABELS, TABLE4  # noqa: E402

__all__ = ["population_spec", "delay_spec", "run_population", "run_delay", "in_bands", "robustness_section",
           "LAWS", "DELAYS_S", "SAMPLES_REPORT"]

LAWS = ("pid", "gpc", "lqmpc", "lqmpc-mimo")
#: Robots in the report's population (the shipped sweep has 100).
SAMPLES_REPORT = 10
#: Delays of the delay study [s]: 0 to just under the 10 ms period.
DELAYS_S = (0.0, 0.002, 0.004, 0.006, 0.008, 0.0099)
#: The middle delay of the report's table [s] (LQ-MPC's PIC32 time).
DELAY_MID_S = PIC32_DELAY_S["lqmpc"]
#: A delay degrades a law when its peak input exceeds the delay-free one by this factor (or it leaves the
#: overshoot band).
INPUT_RISE_MAX = 1.2
#: The reproduction's bands around the paper's Table 4 (experiments.paper.BANDS_MUJOCO), per metric.
BANDS = {"rise_time_s": BANDS_MUJOCO["rise_s"], "overshoot_pct": BANDS_MUJOCO["overshoot_pct"],
         "max_abs_input_v": BANDS_MUJOCO["max_input_rel"], "final_error_counts": BANDS_MUJOCO["final_error_counts"]}
#: The full study, the one home of the population's grid and distributions.
SPEC_TOML = Path(__file__).resolve().parent / "sweeps" / "robustness.toml"
SHORT = {"pid": "PID", "gpc": "GPC", "lqmpc": "LQMPC", "lqmpc-mimo": "coupled"}
METRICS = ("rise_time_s", "overshoot_pct", "max_abs_input_v", "final_error_counts", "electrical_energy_j")
UNITS = {"rise_time_s": "rise time [s]", "overshoot_pct": "overshoot [%]", "max_abs_input_v": "max |u| [V]",
         "final_error_counts": "final error [counts]", "electrical_energy_j": "electrical energy [J]"}


def full_spec() -> dict:
    """The full study, experiments/sweeps/robustness.toml, as a dict."""
    return read_toml(SPEC_TOML)[0]


def population_spec(samples: int = SAMPLES_REPORT) -> dict:
    """The report's population: the full study (experiments/sweeps/robustness.toml) with ``samples`` robots
    and no stored traces."""
    doc = full_spec()
    doc["sweep"]["traces"] = False
    doc["random"]["samples"] = samples
    return doc


def _distributions(doc: dict) -> str:
    """The random table of a spec in words, from the parsed distributions (every kind the spec parser takes):
    'model.mass_scale U(0.8, 1.2), model.tyre_friction x U(0.7, 1.3), ...'."""
    letter = {"uniform": "U", "normal": "N", "loguniform": "logU", "randint": "randint", "choice": "one of "}
    out = []
    for path, d in parse_spec(doc, source="robustness").random.items():
        args = ", ".join(f"{a:g}" if isinstance(a, (int, float)) and not isinstance(a, bool) else str(a)
                         for a in d.args)
        out.append(f"{path} {'x ' if d.relative else ''}{letter[d.kind]}({args})")
    return ", ".join(out)


def _runs(doc: dict) -> list[dict]:
    return expand(parse_spec(doc, source="robustness"))


def delay_spec() -> dict:
    """The delay study as a sweep spec: the nominal robot, each law, each delay, with and without delay_comp."""
    return {"sweep": {"name": "robustness-delay", "traces": False},
            "grid": {"controller": ["pid", "gpc", "lqmpc"], "loop": {"delay": list(DELAYS_S)},
                     "gpc": {"delay_comp": [False, True]}, "lqmpc": {"delay_comp": [False, True]}}}


def _workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def run_population(samples: int = SAMPLES_REPORT, executor: str = "local") -> list[dict]:
    rows = run_rows(_runs(population_spec(samples)), executor=executor, workers=_workers())
    return list(rows.values())


def run_delay(executor: str = "local") -> list[dict]:
    rows = run_rows(_runs(delay_spec()), executor=executor, workers=_workers())
    return list(rows.values())


def in_bands(row: dict, side: str = "left") -> dict:
    """Whether one run is inside each of the reproduction's bands around the paper's Table 4."""
    p = TABLE4.get(row["controller"]) or TABLE4["lqmpc"]          # the coupled law against LQ-MPC's row
    return {"rise_time_s": abs(row[f"rise_time_s_{side}"] - p["rise_time_s"]) <= BANDS["rise_time_s"],
            "overshoot_pct": row[f"overshoot_pct_{side}"] <= BANDS["overshoot_pct"],
            "max_abs_input_v": abs(row[f"max_abs_input_v_{side}"] / p["max_abs_input_v"] - 1)
            <= BANDS["max_abs_input_v"],
            "final_error_counts": row[f"final_error_counts_{side}"] <= BANDS["final_error_counts"]}


def _group(rows, **match):
    out = [r for r in rows if all(r.get(k) == v for k, v in match.items())]
    return sorted(out, key=lambda r: r["sample"] if r.get("sample") is not None else 0)


def population_numbers(rows: list[dict]) -> dict:
    """Per law and design: median and 5-95 % range of each metric, fraction inside each band, failures."""
    out = {}
    for law in LAWS:
        for design in ("paper", "identified"):
            g = _group(rows, controller=law, **{"design.model": design})
            ok = [r for r in g if r["status"] == "ok"]
            cell = {"runs": len(g), "failed": len(g) - len(ok), "metrics": {}, "inside_bands_pct": {}}
            for m in METRICS:
                v = np.array([r[f"{m}_left"] for r in ok], dtype=float)
                v = v[np.isfinite(v)]
                cell["metrics"][m] = ({"median": float(np.median(v)), "p5": float(np.quantile(v, 0.05)),
                                       "p95": float(np.quantile(v, 0.95))} if v.size else None)
            bands = [in_bands(r) for r in ok]
            for b in BANDS:
                cell["inside_bands_pct"][b] = 100.0 * float(np.mean([x[b] for x in bands])) if bands else None
            cell["inside_all_pct"] = 100.0 * float(np.mean([all(x.values()) for x in bands])) if bands else None
            cell["design_tau_median_s"] = (float(np.median([r["design_tau"] for r in ok]))
                                           if ok and design == "identified" else None)
            out[f"{law}/{design}"] = cell
    return out


def delay_numbers(rows: list[dict]) -> dict:
    """Per law (and compensation): overshoot and max |u| against the delay; the delay at which each law first
    leaves the overshoot band or raises its peak input by 20 %."""
    out = {}
    for law, comp in (("pid", None), ("gpc", False), ("gpc", True), ("lqmpc", False), ("lqmpc", True)):
        match = {"controller": law} if comp is None else {"controller": law, f"{law}.delay_comp": comp}
        g = sorted(_group(rows, **match), key=lambda r: r["loop.delay"])
        key = law if comp is None else f"{law}{'+comp' if comp else ''}"
        d = [r["loop.delay"] for r in g]
        ov = [r["overshoot_pct_left"] for r in g]
        um = [r["max_abs_input_v_left"] for r in g]
        first = next((x for x, o, u in zip(d, ov, um) if o > BANDS["overshoot_pct"] or u > INPUT_RISE_MAX * um[0]), None)
        out[key] = {"delay_s": d, "overshoot_pct": ov, "max_abs_input_v": um, "first_degraded_delay_s": first}
    return out


def _fig_population(figdir: Path, rows: list[dict]) -> str:
    fname = "robustness_population.png"
    fig, axes = plt.subplots(1, 4, figsize=(16, 4.5))
    for ax, m in zip(axes, METRICS[:4]):
        data, colors = [], []
        for law in LAWS:
            for design, c in (("paper", "tab:blue"), ("identified", "tab:orange")):
                v = [r[f"{m}_left"] for r in _group(rows, controller=law, **{"design.model": design})
                     if r["status"] == "ok" and np.isfinite(r[f"{m}_left"])]
                data.append(v)
                colors.append(c)
        bp = ax.boxplot(data, patch_artist=True, widths=0.6)
        for patch, c in zip(bp["boxes"], colors):
            patch.set_facecolor(c)
            patch.set_alpha(0.5)
        ax.set_xticks(np.arange(len(LAWS)) * 2 + 1.5, [SHORT[law] for law in LAWS], fontsize=8)
        _style(ax, "", UNITS[m], legend=False)
    from matplotlib.patches import Patch
    axes[0].legend(handles=[Patch(color="tab:blue", alpha=0.5, label="paper design (Eq. 5)"),
                            Patch(color="tab:orange", alpha=0.5, label="identified design")], fontsize=8)
    title = "Robustness: paired population of robots (paper vs identified design, PIC32 delays, battery)"
    _save(fig, figdir, fname, title)
    return fname


def _fig_delay(figdir: Path, dn: dict) -> str:
    fname = "robustness_delay.png"
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 4.5))
    for key, v in dn.items():
        ls = "--" if key.endswith("+comp") else "-"
        d = 1e3 * np.asarray(v["delay_s"])
        a1.plot(d, v["overshoot_pct"], ls, marker="o", label=key)
        a2.plot(d, v["max_abs_input_v"], ls, marker="o", label=key)
    for x in PIC32_DELAY_S.values():
        for a in (a1, a2):
            a.axvline(1e3 * x, color="0.8", lw=0.8)
    _style(a1, "computation delay [ms]", "overshoot [%]")
    _style(a2, "computation delay [ms]", "max |u| [V]")
    _save(fig, figdir, fname, "Computation delay from 0 to one period (grey: the paper's PIC32 times); "
                              "dashed: designed for the delay")
    return fname


def robustness_section(out_dir: Path, samples: int = SAMPLES_REPORT, executor: str = "local"):
    """Run both studies, draw their figures, return (markdown lines, results)."""
    figdir = Path(out_dir) / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    pop = run_population(samples, executor)
    dly = run_delay(executor)
    pn, dn = population_numbers(pop), delay_numbers(dly)
    f1, f2 = _fig_population(figdir, pop), _fig_delay(figdir, dn)
    full = full_spec()
    delays = ", ".join(f"{SHORT[k]} {1e3 * v:g} ms" for k, v in PIC32_DELAY_S.items())
    L = ["## Robustness on the robot's hardware", "",
         f"{samples} robots drawn once and met by every law (common random numbers): {_distributions(full)}; each "
         f"law with its PIC32 iteration time as computation delay ({delays}), designed from the paper's model "
         "(Eq. 5) or from a model identified on that robot (`design.model = \"identified\"`). Left wheel, 1 rad "
         f"step; bands: rise within {BANDS['rise_time_s']:g} s of the paper, overshoot <= {BANDS['overshoot_pct']:g} "
         f"%, max |u| within {100 * BANDS['max_abs_input_v']:g} %, final error <= {BANDS['final_error_counts']:g} "
         f"counts. The full study ({full['random']['samples']} robots) is "
         "`wmr-sim sweep experiments/sweeps/robustness.toml`.", "",
         "| law | design | runs (failed) | rise [s] median (5-95 %) | overshoot [%] | max \\|u\\| [V] | "
         "final error [counts] | inside all bands [%] |",
         "|---|---|---|---|---|---|---|---|"]

    def rng(c, m, fmt):
        v = c["metrics"][m]
        return "–" if v is None else f"{format(v['median'], fmt)} ({format(v['p5'], fmt)}-{format(v['p95'], fmt)})"
    for key, c in pn.items():
        law, design = key.split("/")
        tau = f", tau {c['design_tau_median_s']:.4f} s" if c["design_tau_median_s"] else ""
        L.append(f"| {CONTROLLER_LABELS.get(law, law)} | {design}{tau} | {c['runs']} ({c['failed']}) | "
                 f"{rng(c, 'rise_time_s', '.3f')} | {rng(c, 'overshoot_pct', '.2f')} | "
                 f"{rng(c, 'max_abs_input_v', '.2f')} | {rng(c, 'final_error_counts', '.1f')} | "
                 f"{'–' if c['inside_all_pct'] is None else format(c['inside_all_pct'], '.0f')} |")
    L += ["", f"![robustness population](figures/{f1})", ""]
    best = max((k for k in pn if pn[k]["inside_all_pct"] is not None), key=lambda k: pn[k]["inside_all_pct"])
    worst = min((k for k in pn if pn[k]["inside_all_pct"] is not None), key=lambda k: pn[k]["inside_all_pct"])
    L += [f"Most often inside every band: {best.replace('/', ', ')} design ({pn[best]['inside_all_pct']:.0f} % of "
          f"the robots); least often: {worst.replace('/', ', ')} design ({pn[worst]['inside_all_pct']:.0f} %).", ""]
    at = f"{1e3 * DELAYS_S[0]:g} / {1e3 * DELAY_MID_S:g} / {1e3 * DELAYS_S[-1]:g}"
    L += ["### Computation delay", "",
          f"The nominal robot, each law with a computation delay from {1e3 * DELAYS_S[0]:g} to "
          f"{1e3 * DELAYS_S[-1]:g} ms (the period is {1e3 * TS:g} ms), with and without `delay_comp` (the law "
          "designed on the model with that delay):", "",
          f"![computation delay](figures/{f2})", "",
          f"| law | overshoot [%] at {at} ms | max \\|u\\| [V] at {at} ms | first delay out of the overshoot band "
          f"or +{100 * (INPUT_RISE_MAX - 1):.0f} % input |", "|---|---|---|---|"]
    for key, v in dn.items():
        i4 = v["delay_s"].index(DELAY_MID_S)
        fd = v["first_degraded_delay_s"]
        L.append(f"| {key} | {v['overshoot_pct'][0]:.2f} / {v['overshoot_pct'][i4]:.2f} / {v['overshoot_pct'][-1]:.2f} "
                 f"| {v['max_abs_input_v'][0]:.2f} / {v['max_abs_input_v'][i4]:.2f} / {v['max_abs_input_v'][-1]:.2f} "
                 f"| {f'none up to {1e3 * DELAYS_S[-1]:g} ms' if fd is None else f'{1e3 * fd:g} ms'} |")
    deg = {k: v["first_degraded_delay_s"] for k, v in dn.items() if not k.endswith("+comp")}
    firsts = sorted((d, k) for k, d in deg.items() if d is not None)
    pic = {law: PIC32_DELAY_S[law] for law in ("pid", "gpc", "lqmpc")}
    ok_at_pic = [law for law in pic if deg[law] is None or deg[law] > pic[law]]
    L += ["", ("First to degrade as the delay grows: " + ", ".join(f"{k} at {1e3 * d:g} ms" for d, k in firsts) + ".")
          if firsts else "No law leaves the bands below one period of delay.",
          f"At the paper's own PIC32 timings, the laws that keep their overshoot within {BANDS['overshoot_pct']:g} % "
          f"and their peak input within +{100 * (INPUT_RISE_MAX - 1):.0f} % of the delay-free one: "
          f"{', '.join(ok_at_pic) or 'none'} (of {', '.join(pic)}). This is what "
          "the testbed predicts for the paper's robot: the iteration times it measured on the PIC32 "
          + ("do not take its laws out of these bands on the 1 rad step." if len(ok_at_pic) == len(pic) else
             "take the others out of these bands."),
          "The PID's tuning (Table 3) uses no model: its two design rows are the same law.", ""]
    return L, jsonable({"population": pn, "delay": dn, "samples": samples, "figures": [f"figures/{f1}",
                                                                                      f"figures/{f2}"]})
