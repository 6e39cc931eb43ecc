"""``wmr-sim reproduce``: every experiment of the paper on the MuJoCo robot, in one report.

Writes ``OUT/report.md`` (readable alone: what was run, tables, figures inline,
comments computed from the numbers), ``OUT/figures/*.png`` (each titled with
the paper figure it reproduces), ``OUT/results.json`` (every number in the
report) and ``OUT/recordings/*.rrd`` (one per manoeuvre, rerun viewer:
``wmr-sim replay FILE.rrd``), and a "Beyond the paper" section
(:mod:`experiments.beyond`: coupled LQ-MPC under a one-wheel disturbance,
noise and the T-filter, stiction, path tracking), and a "Robustness on the robot's hardware" section
(:mod:`experiments.robustness`: a population of robots with the PIC32 delays and a battery, paper
and identified designs; the computation delay from 0 to one period). Nothing in the report is typed in: every figure
and number is computed here by running the code. Wall-clock times are
printed, never stored, so that two runs give bit-identical results.

References
----------
Huynh, Verlinden, Vande Wouwer (2017), J. Intell. Robot. Syst.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path


import controllers
from wmr_sim.identify import identify
from wmr_sim.run import PAPER_STEP, TS, RunDef, build_plant
from wmr_sim.progress import progress
from wmr_sim.store import atomic_write_text, check_folder, jsonable

from . import figures
from .beyond import beyond_section
from .pathfollow import pathfollow_section
from .robustness import robustness_section
from .manoeuvres import cornering_metrics, cornering_setpoints, track
from .paper import BANDS_MUJOCO, CONTROLLER_LABELS, ENERGY_BENEFIT_CLAIM_PCT, MCAS_ROWS_NC40, PID_PHASE_MARGIN_DEG, \
    TABLE4
from .table4 import CONTROLLERS, table4

__all__ = ["reproduce"]

#: Table 4 columns compared at half the timestep (relative change), and the absolute ones.
TIMESTEP_REL = ("rise_time_s", "settling_time_s", "max_abs_input_v", "input_energy_v2s", "electrical_energy_j")
TIMESTEP_ABS = ("overshoot_pct", "input_benefit_pct", "final_error_counts")
#: Relative nudges of the step height that measure how sensitive a figure is at a fixed timestep. A figure
#: that a 0.02 % change of the step already moves by more than the 2 % goal (the energy a quantisation limit
#: cycle spends at rest depends on where the set point falls between two counts) cannot show convergence in
#: the timestep; its timestep change is compared with that sensitivity instead.
STEP_NUDGES = (2e-4, -2e-4)
TIMESTEP_GOAL_PCT = 2.0


def _f(v, fmt=".3g", none="–"):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return none
    return format(v, fmt)


def _check(ok: bool) -> str:
    return "yes" if ok else "**no**"


def _table4_section(lin: dict, mj: dict, half: dict, nudged: list[dict]) -> tuple[list[str], dict]:
    L = ["## Table 4: 1 rad step, paper vs linear plant vs MuJoCo robot", "",
         "Both wheels step by 1 rad at t0 = 1 s; 4 s; 100 Hz; paper tuning. On MuJoCo the signed "
         "0.66 V friction feedforward is added and the controllers act on the odometer counts. "
         "Rise time 10-90 %; settling into a 5 % band measured from the 10 % crossing (the convention "
         "that reproduces the paper's settling times; see docs/controllers.md); max |u| is the controller "
         "output (friction feedforward excluded); input benefit = 1 - max|u| / max|u_PID|; input energy "
         "= integral of u^2 dt; electrical energy = integral of U i dt at the motor terminals.", "",
         "| controller | plant | rise [s] | settling [s] | overshoot [%] | max \\|u\\| [V] | input benefit [%] "
         "| u² energy [V²s] | u² energy benefit [%] |",
         "|---|---|---|---|---|---|---|---|---|"]
    for name in CONTROLLERS:
        p = TABLE4[name]
        L.append(f"| {CONTROLLER_LABELS[name]} | paper | {p['rise_time_s']} | {p['settling_time_s']} | "
                 f"{p['overshoot_pct']:g} | {p['max_abs_input_v']} | "
                 f"{'ref.' if p['input_benefit_pct'] is None else _f(p['input_benefit_pct'], '.0f')} | – | – |")
        for label, res in (("linear", lin), ("MuJoCo", mj)):
            r = res["rows"][name]
            ben = "ref." if name == "pid" else _f(r["input_benefit_pct"], ".1f")
            eb = "ref." if name == "pid" else _f(r["input_energy_benefit_pct"], ".1f")
            L.append(f"| | {label} | {r['rise_time_s']:.3f} | {r['settling_time_s']:.3f} | "
                     f"{r['overshoot_pct']:.2f} | {r['max_abs_input_v']:.2f} | {ben} | "
                     f"{r['input_energy_v2s']:.3f} | {eb} |")
    L += ["", "MuJoCo only:", "",
          "| controller | final error [counts] | peak terminal voltage [V] | electrical energy [J] | "
          "electrical energy benefit [%] | RMS MuJoCo - linear [rad] | peak slip [rad] |",
          "|---|---|---|---|---|---|---|"]
    for name in CONTROLLERS:
        r = mj["rows"][name]
        eb = "ref." if name == "pid" else _f(r["electrical_energy_benefit_pct"], ".1f")
        L.append(f"| {CONTROLLER_LABELS[name]} | {r['final_error_counts']:.2f} | {r['max_terminal_voltage_v']:.2f} | "
                 f"{r['electrical_energy_j']:.3f} | {eb} | {r['rms_vs_linear_rad']:.4f} | {r['peak_slip_rad']:.4f} |")

    # Acceptance against the paper (bands of the reproduction issue), computed here.
    checks = {}
    b = BANDS_MUJOCO
    L += ["", f"Agreement with the paper on the MuJoCo robot (bands: rise ±{b['rise_s']:g} s, overshoot ≤ "
          f"{b['overshoot_pct']:g} %, max |u| ±{100 * b['max_input_rel']:g} %, input benefit ±{b['benefit_pp']:g} "
          f"points, final error ≤ {b['final_error_counts']:g} counts, RMS to the linear plant ≤ "
          f"{b['rms_vs_linear_rad']:g} rad):", "",
          "| controller | rise | overshoot | max \\|u\\| | benefit | final error | RMS vs linear |",
          "|---|---|---|---|---|---|---|"]
    for name in CONTROLLERS:
        r, p = mj["rows"][name], TABLE4[name]
        c = {
            "rise": abs(r["rise_time_s"] - p["rise_time_s"]) <= BANDS_MUJOCO["rise_s"],
            "overshoot": r["overshoot_pct"] <= BANDS_MUJOCO["overshoot_pct"],
            "max_input": abs(r["max_abs_input_v"] / p["max_abs_input_v"] - 1) <= BANDS_MUJOCO["max_input_rel"],
            "benefit": (p["input_benefit_pct"] is None
                        or abs(r["input_benefit_pct"] - p["input_benefit_pct"]) <= BANDS_MUJOCO["benefit_pp"]),
            "final_error": r["final_error_counts"] <= BANDS_MUJOCO["final_error_counts"],
            "rms_vs_linear": r["rms_vs_linear_rad"] <= BANDS_MUJOCO["rms_vs_linear_rad"],
        }
        checks[name] = c
        L.append(f"| {CONTROLLER_LABELS[name]} | " + " | ".join(_check(v) for v in c.values()) + " |")
    lin_pid_err = lin["rows"]["pid"]["final_error_rad"] / mj["count_rad"]
    if not checks["pid"]["final_error"]:
        L += ["", f"The PID misses the 2-count final error: {mj['rows']['pid']['final_error_counts']:.1f} counts "
              f"at t = 4 s. The linear plant, with no friction and no quantisation, is {lin_pid_err:.1f} counts "
              "short at the same instant: it is the slow integral tail (tau_i = 1.24 s) of the paper's PID after "
              "its anti-windup phase, not a property of the robot model."]
    gpc_e = mj["rows"]["gpc"]["electrical_energy_benefit_pct"]
    lq_e = mj["rows"]["lqmpc"]["electrical_energy_benefit_pct"]
    L += ["", f"Energy: the paper concludes that MPC saves up to {ENERGY_BENEFIT_CLAIM_PCT:.0f} % of the energy. "
          f"On the robot the electrical energy (integral of U i dt) of GPC is {gpc_e:.0f} % and of LQ-MPC "
          f"{lq_e:.0f} % below the PID's; the controller-side measure (integral of u^2 dt) gives "
          f"{mj['rows']['gpc']['input_energy_benefit_pct']:.0f} % and "
          f"{mj['rows']['lqmpc']['input_energy_benefit_pct']:.0f} %."]

    # Timestep independence.
    def rel(a, b, k):
        return 100.0 * (b[k] / a[k] - 1.0) if a[k] else 0.0
    changes, floors = {}, {}
    for name in CONTROLLERS:
        a, b = mj["rows"][name], half["rows"][name]
        ch = {k: rel(a, b, k) for k in TIMESTEP_REL}
        ch.update({k: b[k] - a[k] for k in TIMESTEP_ABS})
        changes[name] = ch
        floors[name] = {k: max(abs(rel(a, n["rows"][name], k)) for n in nudged) for k in TIMESTEP_REL}
    # Not counted: a figure a tiny change of the step already moves by more than the goal, and that the timestep
    # moves by no more than that (one the timestep moves further is counted: it is not excused by the nudge).
    sensitive = {(name, k) for name in CONTROLLERS for k in TIMESTEP_REL
                 if floors[name][k] > TIMESTEP_GOAL_PCT and abs(changes[name][k]) <= floors[name][k]}
    worst = max((abs(changes[name][k]) for name in CONTROLLERS for k in TIMESTEP_REL if (name, k) not in sensitive),
                default=0.0)
    L += ["", f"### Timestep independence (physics timestep {mj['timestep_s'] * 1e3:g} ms vs "
          f"{half['timestep_s'] * 1e3:g} ms)", "",
          "| controller | " + " | ".join(f"{k} [%]" for k in TIMESTEP_REL) + " | "
          + " | ".join(f"{k} [abs]" for k in TIMESTEP_ABS) + " |",
          "|---|" + "---|" * (len(TIMESTEP_REL) + len(TIMESTEP_ABS))]
    for name, ch in changes.items():
        L.append(f"| {CONTROLLER_LABELS[name]} | " + " | ".join(f"{ch[k]:+.2f}" for k in TIMESTEP_REL) + " | "
                 + " | ".join(f"{ch[k]:+.2f}" for k in TIMESTEP_ABS) + " |")
    nudge = max(abs(x) for x in STEP_NUDGES) * 100
    L += ["", f"Largest relative change of a Table 4 figure when halving the timestep: {worst:.2f} % "
          f"({'within' if worst < TIMESTEP_GOAL_PCT else 'outside'} the {TIMESTEP_GOAL_PCT:g} % goal). Overshoot, "
          "benefit and final error are given as absolute changes (percentage points, counts): the overshoot is "
          "one or two odometer counts, so its relative change is that of an integer."]
    over = [(name, k) for name in CONTROLLERS for k in TIMESTEP_REL
            if (name, k) not in sensitive and abs(changes[name][k]) >= TIMESTEP_GOAL_PCT]
    if over:
        def what(name, k):
            a, b = mj["rows"][name][k], half["rows"][name][k]
            if k.endswith("_time_s"):     # a time measured at the control samples
                return f"{a:.4f} -> {b:.4f} s, {abs(b - a) / TS:.1f} control periods"
            return f"{a:.4g} -> {b:.4g}"
        L += ["", "Outside the goal: " + "; ".join(
            f"{CONTROLLER_LABELS[name]} {k} {changes[name][k]:+.2f} % ({what(name, k)}; a {nudge:g} % change of the "
            f"step moves it by up to {floors[name][k]:.1f} %)" for name, k in over)
            + ". These figures are set by the control sample in which an odometer count is crossed, so they move "
              "in whole samples rather than converge smoothly."]
    if sensitive:
        items = "; ".join(f"{CONTROLLER_LABELS[name]} {k}: {changes[name][k]:+.2f} % with half the timestep, "
                          f"up to {floors[name][k]:.1f} % with a {nudge:g} % higher or lower step"
                          for name, k in sorted(sensitive))
        L += ["", f"Not counted above, because at a fixed timestep a {nudge:g} % change of the step height already "
              f"moves them by more than {TIMESTEP_GOAL_PCT:g} %, and the timestep by no more than that (the energy of a quantisation limit cycle at rest "
              f"depends on where the set point falls between two counts; a peak, on the sample a count is crossed "
              f"in): {items}."]
    return L, {"checks_mujoco": checks, "timestep_changes": changes, "timestep_worst_rel_pct": worst,
               "step_nudge_sensitivity_pct": floors,
               "timestep_not_counted": sorted(f"{name}.{k}" for name, k in sensitive)}


def reproduce(out: str | Path = "out", rrd: bool = True, timestep: float | None = None,
              log=print) -> dict:
    """Run every experiment and write the report; return the results dict (also ``results.json``)."""
    out = Path(out)
    figdir = out / "figures"
    recdir = out / "recordings"
    for d in (figdir, recdir) if rrd else (figdir,):   # before any work: an unwritable --out is said at once
        check_folder(d)
    t_start = time.perf_counter()
    results: dict = {"paper": "Huynh, Verlinden, Vande Wouwer (2017), J. Intell. Robot. Syst."}
    figs: list[dict] = []
    fig_funcs = list(figures.ALL)
    n_tasks = 7 + len(fig_funcs) + len(CONTROLLERS)
    with progress(n_tasks, "reproduce") as bar:
        ident = identify(timestep=timestep)
        results["identification"] = ident.as_dict()
        bar.update(1)
        lin = table4("linear")
        bar.update(1)
        mj = table4("mujoco", timestep=timestep)
        bar.update(1)
        half_ts = (mj["timestep_s"]) / 2
        half = table4("mujoco", timestep=half_ts, linear=False)
        nudged = [table4("mujoco", timestep=timestep, amplitude=PAPER_STEP["amplitude"] * (1 + x), linear=False)
                  for x in STEP_NUDGES]
        bar.update(1)
        results["table4"] = {"linear": lin, "mujoco": mj, "mujoco_half_timestep": half}
        for fn in fig_funcs:
            figs.append(fn(figdir))
            bar.update(1)
        results["figures"] = {f["id"]: {k: v for k, v in f.items() if k != "id"} for f in figs}
        plant = build_plant(RunDef.from_keys({"plant.kind": "mujoco", "plant.timestep": timestep}))
        man = cornering_setpoints(plant)
        corner = {}
        for name in CONTROLLERS:
            tr = track(name, plant, man, record_bodies=rrd)
            corner[name] = cornering_metrics(tr, man)
            if rrd:
                from wmr_sim.recording import record_trace
                path = recdir / f"cornering_{name}.rrd"
                record_trace(path, tr, plant, name=f"cornering-{name}")
                corner[name]["recording"] = str(path.relative_to(out))
            bar.update(1)
        results["cornering"] = {"segments": [repr(s) for s in man.segments],
                                "planned_final_pose": [float(v) for v in man.pose[-1]],
                                "rows": corner}
        beyond_lines, results["beyond"] = beyond_section(out, rrd)
        bar.update(1)
        robust_lines, results["robustness"] = robustness_section(out)
        bar.update(1)
        path_lines, results["path_following"] = pathfollow_section(out)
        bar.update(1)
        if rrd:
            written = [r["recording"] for r in corner.values()] + list(results["beyond"]["beyond_paths"]["recordings"])
            results["combined_recordings"] = _combine_recordings(out, recdir, written)
    pm = controllers.pid_phase_margin()
    pmc = controllers.pid_phase_margin(continuous=True)
    nc40 = controllers.build("lqmpc", {"nc": 40, "constrained": True}).params["mcas_rows"]
    results["pid_phase_margin_deg"] = {"discrete": pm["pm_deg"], "continuous": pmc["pm_deg"],
                                       "paper": PID_PHASE_MARGIN_DEG}
    results["mcas_rows_nc40"] = {"here": nc40, "paper": MCAS_ROWS_NC40}

    report, extra = _report(results, figs, lin, mj, half, nudged, ident, corner, man, pm, pmc, nc40, rrd)
    results.update(extra)
    report += beyond_lines + robust_lines + path_lines
    atomic_write_text(out / "results.json", json.dumps(jsonable(results), indent=1, sort_keys=True))
    atomic_write_text(out / "report.md", "\n".join(report) + "\n")
    n_fig = len(list(figdir.glob("*.png")))
    n_rec = len(list(recdir.glob("*.rrd"))) if rrd else 0
    log(f"wrote {out / 'report.md'}, {out / 'results.json'}, {n_fig} figures"
        + (f", {n_rec} recordings" if rrd else "") + f" in {time.perf_counter() - t_start:.1f} s")
    return results


def _combine_recordings(out: Path, recdir: Path, written: list[str]) -> dict:
    """One recording per manoeuvre with every law's run side by side (cornering, each path), from the
    recordings this run wrote (``written``, relative to ``out``; not whatever else lies in the folder)."""
    from wmr_sim.recording import merge_recordings
    done = {}
    for stem in ("cornering", "path_eight", "path_square"):
        files = sorted(out / w for w in written if Path(w).stem.startswith(stem + "_"))
        if len(files) > 1:
            path, _ = merge_recordings(files, recdir / f"{stem}_all.rrd",
                                       labels=[p.stem[len(stem) + 1:] for p in files])
            done[stem] = {"file": str(path.relative_to(out)), "runs": [p.stem[len(stem) + 1:] for p in files]}
    return done


def _report(results, figs, lin, mj, half, nudged, ident, corner, man, pm, pmc, nc40, rrd):
    import platform

    import mujoco

    d = ident.as_dict()
    L = ["# wmr-sim: reproduction of Huynh, Verlinden & Vande Wouwer (2017) on a MuJoCo robot", "",
         "This report is generated by `wmr-sim reproduce`: every number and figure below comes from "
         "running the simulations in this run. The paper compared a PID controller with two model "
         "predictive controllers (GPC, LQ-MPC) for positioning the wheels of a two-wheeled mobile robot, "
         "simulated with Matlab (linear model) and EasyDyn (multibody). Here the multibody model is an "
         "8-body MuJoCo robot (`robot_mjcf/`) with a DC-motor actuator (Eqs. 1-3), gearbox friction "
         "equal to the paper's 0.66 V compensation, and odometers quantised to 1440 counts a revolution.", "",
         f"Software: MuJoCo {mujoco.__version__}, Python {platform.python_version()}; physics timestep "
         f"{mj['timestep_s'] * 1e3:g} ms, control period 10 ms.", ""]

    L += ["## Identification (Figs. 5-6)", "",
          "Successive 1 V steps from 0 to 12 V on both motors with the 0.66 V friction compensation, "
          "odometers sampled at 50 Hz, a first-order model K / (tau s + 1) fitted to each step (scipy "
          "curve_fit on the measured angle), averaged over the steps and both wheels.", "",
          "| | K [rad/s/V] | tau [s] |", "|---|---|---|",
          f"| paper (Eq. 5) | {d['K_paper']} | {d['tau_paper']} |",
          f"| MuJoCo robot | {d['K']:.4f} ({d['K_error_pct']:+.2f} %) | {d['tau']:.4f} ({d['tau_error_pct']:+.2f} %) |",
          "", f"Wheel slip during identification (true wheel angle vs odometer, end of the run): "
          f"{d['slip_pct']:.3f} %.", ""]
    L += ["## The PID loop (Table 3, Fig. 8)", "",
          f"Phase margin of C(z) G(z) at Ts = 0.01 s: {pm['pm_deg']:.1f} degrees (crossover "
          f"{pm['wc_rad_s']:.1f} rad/s); of the continuous-time loop C(s) G(s): {pmc['pm_deg']:.1f} degrees. "
          f"The paper tuned for {PID_PHASE_MARGIN_DEG:.0f} degrees: its tuning was made in continuous time; "
          "the zero-order hold and the backward-difference PID of Eq. (6) cost the difference "
          "(docs/controllers.md).", ""]
    t4, extra = _table4_section(lin, mj, half, nudged)
    L += t4 + [""]
    L += ["## LQ-MPC constraint set", "",
          f"Maximal controlled admissible set (Gilbert-Tan) for n_c = 40 and |u| <= 12 V: t has {nc40} rows "
          f"(paper: {MCAS_ROWS_NC40}). The set is built in deviations from the last previewed reference, "
          "where the reference-shift block has no unit eigenvalue, and redundant rows are removed by linear "
          "programming (docs/controllers.md).", ""]

    L += ["## Figures", ""]
    for f in figs:
        L += [f"### {f['title']}", "", f"![{f['title']}]({f['file']})", "", f["comment"], ""]

    L += ["## Cornering manoeuvre on the MuJoCo robot", "",
          "1 m straight, a 90 degree turn to the left in place, 0.5 m straight; trapezoidal profiles "
          "(rim speed <= 0.3 m/s, acceleration <= 0.6 m/s²), wheel radius and track width from the model; "
          f"planned final pose x = {man.pose[-1][0]:.3f} m, y = {man.pose[-1][1]:.3f} m, heading "
          f"{math.degrees(man.pose[-1][2]):.1f} degrees; 1 s hold at the end.", "",
          "| controller | tracking RMS [rad] | tracking max [rad] | final position error [mm] | "
          "final heading error [deg] | peak voltage [V] | electrical energy [J] | peak slip [rad] |"
          + (" recording |" if rrd else ""),
          "|---|---|---|---|---|---|---|---|" + ("---|" if rrd else "")]
    for name, r in corner.items():
        L.append(f"| {CONTROLLER_LABELS[name]} | {r['tracking_rms_rad']:.3f} | {r['tracking_max_rad']:.3f} | "
                 f"{1e3 * r['final_position_error_m']:.1f} | {r['final_heading_error_deg']:+.2f} | "
                 f"{r['peak_terminal_voltage_v']:.2f} | {r['electrical_energy_j']:.2f} | {r['peak_slip_rad']:.4f} |"
                 + (f" `{r['recording']}` |" if rrd else ""))
    best = min(corner, key=lambda k: corner[k]["final_position_error_m"])
    L += ["", f"The smallest final position error is {CONTROLLER_LABELS[best]}'s "
          f"({1e3 * corner[best]['final_position_error_m']:.1f} mm). The set point beyond the n_a-sample "
          "preview is held at its last known value (Eq. 38), so the MPC laws lag a ramp during the cruise "
          "phases; the tracking error is largest there.", ""]
    if rrd:
        L += ["Replay a manoeuvre in the rerun viewer: `wmr-sim replay recordings/cornering_gpc.rrd` "
              "(or `--web` for the web viewer on 127.0.0.1); every law side by side in one scene: "
              f"`wmr-sim replay {results['combined_recordings']['cornering']['file']}` (also "
              + ", ".join(f"`{Path(v['file']).name}`" for k, v in results["combined_recordings"].items()
                          if k != "cornering") + ").", ""]
    L += ["## Reproducibility", "",
          "The same configuration gives bit-identical traces (tests/test_reproduce.py runs the experiments "
          "twice and compares them); no number in this report depends on the wall clock; noise is drawn "
          "from seeded generators.", ""]
    return L, extra
