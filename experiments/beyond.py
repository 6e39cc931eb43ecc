"""Beyond the paper (issue 6): the weaknesses its conclusion names, tested on the MuJoCo robot.

The paper's section 8 names what its design leaves out: the coupling of the
two wheels (one SISO law per motor), a T-filter against measurement noise,
stiction (measured, not modelled) and trajectory tracking (future work).
Each section here runs the controllers on the MuJoCo robot and compares
them as the paper compared its three, plus the two laws beyond it:

========== ==================================================================
key        controller
========== ==================================================================
pid        the paper's PID (Table 3), one per wheel
gpc        the paper's GPC (n_y 28, n_u 1, n_a 18, lambda 1), one per wheel
gpc-t      the same GPC with the T-filter T = 1 - 0.8 z^-1 (:data:`TPOLE`)
lqmpc      the paper's LQ-MPC (R 0.045, n_c 1, n_a 18), one per wheel
lqmpc-mimo ONE coupled LQ-MPC for both wheels (heading weight w_h, default tuning)
========== ==================================================================

Sections (functions in the style of :mod:`experiments.figures`, each
``fn(figdir) -> {"id", "title", "file", "numbers", "comment"}``):

:func:`one_wheel_disturbance`
    A 2 m straight move; a braking torque on the LEFT wheel only, as a
    friction patch (0.3 N m for 1 s during the cruise) and as a step that lasts
    (0.15 N m from t = 3 s); heading error, lateral drift, distance tracking.
:func:`noise_tfilter`
    Seeded Gaussian odometer noise of 0, 1, 2, 4 counts (before the count is
    rounded) on the 1 rad step; input activity (RMS of the voltage increments,
    electrical energy) and tracking error against the true wheel angle.
:func:`stiction`
    Static friction 1.5 times the Coulomb friction (Stribeck decay over 0.5
    rad/s, :class:`~wmr_sim.params.FrictionParams`) against small steps of
    0.02, 0.05 and 0.1 rad: final error in counts, time to within 2 counts,
    output reversals at rest (limit cycles), with and without stiction.
:func:`path_tracking`
    A figure-eight (lemniscate of Bernoulli, 1 m across) and a rounded square
    (1 m, corner radius 0.2 m, 0.1 m clothoid transitions) from
    :mod:`wmr_sim.paths`: cross-track error, final pose error, energy, and a
    rerun recording of each run.

:func:`beyond_section` runs them all and returns the report's "Beyond the
paper" section as markdown lines, with the results. Every number is computed
by running; the noise is seeded, so two calls give bit-identical numbers.

References
----------
Huynh, Verlinden, Vande Wouwer (2017), J. Intell. Robot. Syst., section 8.
Clarke, Mohtadi, Tuffs (1987), Automatica 23(2) (the T-filter).
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import controllers  # noqa: E402
from wmr_sim import paths, setpoints  # noqa: E402
from wmr_sim.loop import Trace  # noqa: E402
from wmr_sim.run import PAPER_STEP, TS, RunDef, build_controllers, build_plant, parameters, simulate  # noqa: E402
from wmr_sim.plants import MujocoPlant  # noqa: E402
from wmr_sim.run.simulate import pose_metrics  # noqa: E402

from wmr_sim.store import jsonable  # noqa: E402

from .figures import _save, _style  # noqa: E402
from .pathfollow import T0 as PATHFOLLOW_T0  # noqa: E402

__all__ = ["KEYS", "LABELS", "SPECS", "TPOLE", "build", "one_wheel_disturbance", "noise_tfilter", "stiction",
           "path_tracking", "disturbance_run", "noise_run", "step_run", "path_run", "beyond_section", "SECTIONS"]

#: T-filter pole of the GPC + T case (T = 1 - TPOLE z^-1).
TPOLE = 0.8
#: Controllers compared in every section: registry name and tuning (None: the paper's).
SPECS = {
    "pid": ("pid", None),
    "gpc": ("gpc", None),
    "gpc-t": ("gpc", {"tpole": TPOLE}),
    "lqmpc": ("lqmpc", None),
    "lqmpc-mimo": ("lqmpc-mimo", None),
}
KEYS = tuple(SPECS)
LABELS = {"pid": "PID", "gpc": "GPC", "gpc-t": f"GPC + T ({TPOLE:g})", "lqmpc": "LQMPC",
          "lqmpc-mimo": "coupled LQMPC"}
COLORS = {"pid": "tab:red", "gpc": "tab:blue", "gpc-t": "tab:cyan", "lqmpc": "tab:green",
          "lqmpc-mimo": "tab:purple"}

# Straight move of the disturbance section: 2 m, rim speed <= 0.3 m/s, acceleration <= 0.6 m/s^2.
STRAIGHT_M, V_MAX, A_MAX = 2.0, 0.3, 0.6
STRAIGHT_T0, STRAIGHT_DURATION = 0.5, 10.0
#: Disturbance scenarios on the LEFT wheel [N m, against the forward motion] and their time window [s).
DISTURBANCES = {
    "patch": {"torque_nm": 0.3, "t_on": 3.0, "t_off": 4.0,
              "text": f"friction patch: 0.3 N m for 1 s during the cruise ({V_MAX * 1.0:g} m of floor)"},
    "step": {"torque_nm": 0.15, "t_on": 3.0, "t_off": math.inf,
             "text": "braking step: 0.15 N m from t = 3 s to the end"},
}
#: Heading weights of the coupled law compared on the friction patch (0 = two SISO laws; the
#: default weight's run is the section's own).
WH_SWEEP = (0.0, 1.0, 4.0, 16.0, 64.0)
# Noise section.
NOISE_LEVELS = (0.0, 1.0, 2.0, 4.0)
NOISE_SEEDS = (1, 2)
NOISE_STEP = dict(PAPER_STEP)
# Stiction section.
STICTION_AMPLITUDES = (0.02, 0.05, 0.1)
STICTION_STEP = {"t0": 0.5, "duration": 3.5}
#: "Reached": within this many counts of the set point; reversals are counted over the last REST_WINDOW s.
REACH_COUNTS = 2.0
REST_WINDOW = 1.5
# Path section.
#: The paths driven, by their names in wmr_sim.paths.NAMED (the runs' setpoint.path).
PATHS = ("eight", "square")
#: The paths' speed profile: the run keys' defaults (path.*), after the rest the path-following study starts
#: its runs with (its open-loop cells are these runs: one start time for both).
PATH_T0 = PATHFOLLOW_T0
PATH_LIMITS = {**{k: parameters()[f"path.{k}"].default for k in ("v_max", "a_max", "a_lat")}, "t0": PATH_T0,
               "hold": parameters()["path.hold"].default}


# ----------------------------------------------------------------------------- helpers
def rundef(key: str, **keys) -> RunDef:
    """The run of controller case ``key`` (:data:`SPECS`) with the dotted run ``keys`` (``**{"seed": 1}``)."""
    name, params = SPECS[key]
    k = {"controller": name, **{f"{name}.{p}": v for p, v in (params or {}).items()}}
    k.update(keys)
    return RunDef.from_keys(k, where=f"beyond {key}")


def build(key: str):
    """What :func:`run_closed_loop` takes for controller ``key``: one coupled law or two SISO laws."""
    return build_controllers(rundef(key))


def _rms(a) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.sqrt(np.mean(a * a)))


def _count(plant: MujocoPlant) -> float:
    """Wheel angle of one odometer count [rad] (odometer resolution times r_odo / r_wheel, from the model)."""
    odo = plant.params.odometer
    return odo.rad_per_count * odo.radius / plant.index.wheel_radius


def _reversals(counts) -> int:
    """Number of changes of direction of an integer count sequence (repeated values skipped)."""
    d = np.diff(np.asarray(counts, dtype=np.int64))
    d = d[d != 0]
    return int(np.sum(np.diff(np.sign(d)) != 0)) if d.size > 1 else 0


def _table(header, rows) -> list[str]:
    return (["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows])


def _f(v, fmt: str) -> str:
    return "–" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, fmt)


def _result(fid, figdir, fname, title, numbers, comment, **extra) -> dict:
    out = {"id": fid, "title": title, "file": f"{Path(figdir).name}/{fname}", "numbers": jsonable(numbers),
           "comment": comment}
    out.update(extra)
    return out


def _heading(tr: Trace) -> np.ndarray:
    """Heading change from the start [rad], unwrapped."""
    return np.unwrap(tr.pose[:, 2]) - tr.pose[0, 2]


# ----------------------------------------------------------------------------- a. one-wheel disturbance
def straight_reference(plant: MujocoPlant) -> np.ndarray:
    """Wheel set point [rad] of the 2 m straight move (trapezoid, rim limits), r from the model."""
    r = plant.index.wheel_radius
    return setpoints.trapezoid(STRAIGHT_M / r, V_MAX / r, A_MAX / r, t0=STRAIGHT_T0, duration=STRAIGHT_DURATION)


def disturbance_torque(n: int, scenario: str) -> np.ndarray:
    """(n, 2) wheel torques [N m]: the braking torque of ``scenario`` on the left wheel, none on the right."""
    d = DISTURBANCES[scenario]
    t = np.arange(n) * TS
    out = np.zeros((n, 2))
    out[(t >= d["t_on"] - 1e-9) & (t < d["t_off"] - 1e-9), 0] = -d["torque_nm"]
    return out


def disturbance_run(key: str, scenario: str, plant: MujocoPlant | None = None, **keys) -> Trace:
    """Controller ``key`` (tuning changed by the dotted run ``keys``) on the straight move with the
    ``scenario`` braking torque."""
    rd = rundef(key, **keys)
    plant = plant or build_plant(rd)
    ref = straight_reference(plant)
    return simulate(rd, plant=plant, reference=ref, disturbance=disturbance_torque(len(ref), scenario))


def disturbance_metrics(tr: Trace, plant: MujocoPlant) -> dict:
    r = plant.index.wheel_radius
    psi = _heading(tr)
    p = tr.pose - tr.pose[0]
    d_ref = r * tr.ref.mean(axis=1)                  # planned distance [m]
    derr = p[:, 0] - d_ref
    return {"max_heading_error_deg": math.degrees(float(np.max(np.abs(psi)))),
            "rms_heading_error_deg": math.degrees(_rms(psi)),
            "final_heading_error_deg": math.degrees(float(psi[-1])),
            "max_lateral_drift_mm": 1e3 * float(np.max(np.abs(p[:, 1]))),
            "final_lateral_drift_mm": 1e3 * float(p[-1, 1]),
            "max_distance_error_mm": 1e3 * float(np.max(np.abs(derr))),
            "final_distance_error_mm": 1e3 * float(derr[-1]),
            "electrical_energy_j": float(np.sum(tr.energy[-1])),
            "peak_terminal_voltage_v": float(np.max(np.abs(tr.voltage)))}


def one_wheel_disturbance(figdir: Path) -> dict:
    """a. Braking torque on the left wheel only during a 2 m straight move: who holds the heading."""
    fname = "beyond_a_disturbance.png"
    title = "Beyond the paper (a) — braking torque on the LEFT wheel only, 2 m straight move"
    plant = build_plant(rundef("pid"))
    runs = {sc: {k: disturbance_run(k, sc, plant) for k in KEYS} for sc in DISTURBANCES}
    rows = {sc: {k: disturbance_metrics(tr, plant) for k, tr in rr.items()} for sc, rr in runs.items()}
    wh_default = float(controllers.defaults("lqmpc-mimo")["wh"])
    wh_rows = {}
    # The heading weight alone, with the paper's output-disturbance observer (so that w_h = 0 is
    # exactly the decoupled LQ-MPC); the default coupled law also estimates an input disturbance.
    for wh in WH_SWEEP:
        tr = disturbance_run("lqmpc-mimo", "patch", plant, **{"lqmpc-mimo.wh": float(wh),
                                                              "lqmpc-mimo.observer": "output"})
        wh_rows[f"{wh:g}"] = disturbance_metrics(tr, plant)
    # wh = 0 must be the decoupled LQ-MPC (the coupling is the only difference being measured).
    wh0_vs_siso = abs(wh_rows["0"]["max_heading_error_deg"] - rows["patch"]["lqmpc"]["max_heading_error_deg"])

    fig, axs = plt.subplots(2, 3, figsize=(15, 8))
    for i, (sc, rr) in enumerate(runs.items()):
        d = DISTURBANCES[sc]
        for k, tr in rr.items():
            p = tr.pose - tr.pose[0]
            kw = {"color": COLORS[k], "lw": 1.3, "label": LABELS[k]}
            axs[i, 0].plot(tr.t, np.degrees(_heading(tr)), **kw)
            axs[i, 1].plot(tr.t, 1e3 * p[:, 1], **kw)
            axs[i, 2].plot(tr.t, 1e3 * (p[:, 0] - plant.index.wheel_radius * tr.ref.mean(axis=1)), **kw)
        for j, (yl, ttl) in enumerate((("heading [deg]", "heading error"), ("y [mm]", "lateral drift"),
                                       ("x - planned [mm]", "distance tracking error"))):
            ax = axs[i, j]
            ax.axvspan(d["t_on"], min(d["t_off"], STRAIGHT_DURATION), color="0.85", alpha=0.6, lw=0)
            _style(ax, "time [s]", yl, legend=(j == 0), loc="best")
            ax.set_title(f"({'abc'[j]}{i + 1}) {ttl} — {sc}: {d['torque_nm']:g} N m", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    _save(fig, figdir, fname, title)

    def better(sc):
        c, s = rows[sc]["lqmpc-mimo"]["max_heading_error_deg"], rows[sc]["lqmpc"]["max_heading_error_deg"]
        return 100.0 * (1.0 - c / s)

    best = {sc: min((k for k in KEYS if k != "lqmpc-mimo"), key=lambda k: rows[sc][k]["max_heading_error_deg"])
            for sc in DISTURBANCES}
    numbers = {"scenarios": {sc: {"torque_nm": d["torque_nm"], "t_on_s": d["t_on"],
                                  "t_off_s": min(d["t_off"], STRAIGHT_DURATION), "text": d["text"]}
                             for sc, d in DISTURBANCES.items()},
               "rows": rows, "wh_sweep_patch": wh_rows, "wh0_minus_decoupled_lqmpc_deg": wh0_vs_siso,
               "coupled_vs_decoupled_lqmpc_heading_reduction_pct": {sc: better(sc) for sc in DISTURBANCES},
               "best_decoupled": best, "wh_default": wh_default,
               "straight_m": STRAIGHT_M, "rim_speed_max_m_s": V_MAX, "rim_accel_max_m_s2": A_MAX}
    rs = rows["step"]
    g_p, gt_p = rows["patch"]["gpc"], rows["patch"]["gpc-t"]
    wh_best = min(wh_rows, key=lambda w: wh_rows[w]["max_heading_error_deg"])
    parts = []
    for sc, rr in rows.items():
        b = best[sc]
        c = rr["lqmpc-mimo"]["max_heading_error_deg"]
        red = better(sc)
        parts.append(
            f"{sc}: the coupled LQMPC turns by at most {c:.2f} deg against "
            f"{rr['lqmpc']['max_heading_error_deg']:.2f} deg for the decoupled LQMPC "
            f"({abs(red):.0f} % {'less' if red > 0 else 'more'}) and drifts "
            f"{rr['lqmpc-mimo']['max_lateral_drift_mm']:.0f} mm sideways against "
            f"{rr['lqmpc']['max_lateral_drift_mm']:.0f} mm; the best decoupled law is {LABELS[b]} "
            f"({rr[b]['max_heading_error_deg']:.2f} deg, {rr[b]['max_lateral_drift_mm']:.1f} mm), "
            + ("which the coupled law beats" if c < rr[b]["max_heading_error_deg"] else
               f"{c / max(rr[b]['max_heading_error_deg'], 1e-9):.1f} times less heading error than the coupled law"))
    offset = (abs(rs["lqmpc"]["final_heading_error_deg"]) > 0.5
              and abs(rs["lqmpc"]["final_heading_error_deg"]) > 5 * abs(rs["gpc"]["final_heading_error_deg"])
              and abs(rs["lqmpc-mimo"]["final_distance_error_mm"]) > 0.5 * abs(rs["lqmpc"]["final_distance_error_mm"]))
    comment = (
        "; ".join(parts) + ". "
        f"With the braking step that lasts, the LQMPC laws end {rs['lqmpc']['final_heading_error_deg']:+.2f} deg "
        f"(decoupled) and {rs['lqmpc-mimo']['final_heading_error_deg']:+.2f} deg (coupled) off heading and "
        f"{rs['lqmpc']['final_distance_error_mm']:+.1f} / {rs['lqmpc-mimo']['final_distance_error_mm']:+.1f} mm off "
        f"distance, GPC {rs['gpc']['final_heading_error_deg']:+.2f} deg and "
        f"{rs['gpc']['final_distance_error_mm']:+.1f} mm, PID {rs['pid']['final_heading_error_deg']:+.2f} deg and "
        f"{rs['pid']['final_distance_error_mm']:+.1f} mm"
        + ("; the LQMPC laws' disturbance estimate is the mismatch of an independent model (Eqs. 30-31), which "
           "moves with whatever voltage the law applies, so a load torque is rejected only as fast as that mismatch "
           "grows, while the CARIMA model of GPC (integral action on Delta u) removes it within seconds; the coupling "
           "reduces the heading part of that error, not the distance part. "
           if offset else ". ")
        + (f"The T-filter, which calms GPC's input under noise (section b), "
           f"{'slows' if gt_p['max_heading_error_deg'] > g_p['max_heading_error_deg'] else 'does not slow'} its "
           f"rejection of the patch: {gt_p['max_heading_error_deg']:.2f} deg and {gt_p['max_lateral_drift_mm']:.1f} mm "
           f"against {g_p['max_heading_error_deg']:.2f} deg and {g_p['max_lateral_drift_mm']:.1f} mm without it. ")
        + "With the paper's output-disturbance observer instead of the default input-disturbance one, "
        f"raising the coupled law's heading weight w_h from 0 to {WH_SWEEP[-1]:g} takes its peak heading error on "
        f"the patch from {wh_rows['0']['max_heading_error_deg']:.2f} to "
        f"{wh_rows[f'{WH_SWEEP[-1]:g}']['max_heading_error_deg']:.2f} deg (smallest at w_h = {wh_best}; default "
        f"{wh_default:g}); w_h = 0 reproduces the decoupled LQMPC to {wh0_vs_siso:.1e} deg.")
    return _result("beyond_disturbance", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- b. noise and the T-filter
def noise_run(key: str, level: float, seed: int) -> Trace:
    """Controller ``key`` on the 1 rad step with odometer noise ``level`` [counts] seeded by ``seed``
    (a fresh robot whose odometers add N(0, level^2) counts from ``default_rng(seed)``)."""
    return simulate(rundef(key, **{"odometer.noise_std_counts": float(level), "seed": int(seed)},
                           **{f"setpoint.{k}": v for k, v in NOISE_STEP.items()}))


def _noise_metrics(tr: Trace, clean: Trace) -> dict:
    du = np.diff(tr.u, axis=0)
    last = tr.t >= tr.t[-1] - 1.0
    return {"du_rms_v": _rms(du), "u_total_variation_v": float(np.mean(np.sum(np.abs(du), axis=0))),
            "electrical_energy_j": float(np.sum(tr.energy[-1])),
            "tracking_rms_rad": _rms(tr.ref - tr.theta),
            "final_second_rms_rad": _rms(tr.ref[last] - tr.theta[last]),
            "deviation_from_noise_free_rms_rad": _rms(tr.theta - clean.theta)}


def noise_tfilter(figdir: Path) -> dict:
    """b. Odometer noise at several levels: input activity and tracking, GPC with and without the T-filter."""
    fname = "beyond_b_noise_tfilter.png"
    title = "Beyond the paper (b) — odometer noise and the GPC T-filter, 1 rad step"
    clean = {k: noise_run(k, 0.0, NOISE_SEEDS[0]) for k in KEYS}
    per = {k: {} for k in KEYS}
    example = {}
    for lev in NOISE_LEVELS:
        for k in KEYS:
            ms = []
            for seed in NOISE_SEEDS:
                tr = clean[k] if lev == 0 else noise_run(k, lev, seed)
                ms.append(_noise_metrics(tr, clean[k]))
                if lev == NOISE_LEVELS[-1] and seed == NOISE_SEEDS[0] and k in ("gpc", "gpc-t"):
                    example[k] = tr
                if lev == 0:
                    break                                   # no random draws without noise: one run is all
            per[k][f"{lev:g}"] = {m: float(np.mean([x[m] for x in ms])) for m in ms[0]}

    fig, axs = plt.subplots(2, 2, figsize=(12, 8.5))
    lv = np.array(NOISE_LEVELS)
    for k in KEYS:
        kw = {"color": COLORS[k], "marker": "o", "lw": 1.4, "label": LABELS[k]}
        axs[0, 0].plot(lv, [per[k][f"{x:g}"]["du_rms_v"] for x in lv], **kw)
        axs[0, 1].plot(lv, [per[k][f"{x:g}"]["electrical_energy_j"] for x in lv], **kw)
        axs[1, 0].plot(lv, [1e3 * per[k][f"{x:g}"]["tracking_rms_rad"] for x in lv], **kw)
    axs[0, 0].set_yscale("log")
    axs[0, 1].set_yscale("log")
    _style(axs[0, 0], "odometer noise [counts, std]", "RMS of Δu [V]")
    axs[0, 0].set_title("(a) input activity", fontsize=10)
    _style(axs[0, 1], "odometer noise [counts, std]", "electrical energy, both motors [J]")
    axs[0, 1].set_title("(b) electrical energy (∫ U i dt)", fontsize=10)
    _style(axs[1, 0], "odometer noise [counts, std]", "RMS(r - θ_true) [mrad]")
    axs[1, 0].set_title("(c) tracking error against the true wheel angle", fontsize=10)
    ax = axs[1, 1]
    for k in ("gpc", "gpc-t"):
        tr = example[k]
        ax.plot(tr.t, tr.u[:, 0], color=COLORS[k], lw=0.9, label=f"{LABELS[k]}: controller output, left")
    _style(ax, "time [s]", "voltage [V]", loc="upper right")
    ax.set_title(f"(d) GPC input with {NOISE_LEVELS[-1]:g} counts of noise (seed {NOISE_SEEDS[0]})", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    _save(fig, figdir, fname, title)

    hi, lo = f"{NOISE_LEVELS[-1]:g}", "0"
    g, gt = per["gpc"], per["gpc-t"]
    red = {m: 100.0 * (1.0 - gt[hi][m] / g[hi][m]) for m in ("du_rms_v", "electrical_energy_j",
                                                            "deviation_from_noise_free_rms_rad")}
    growth = {k: per[k][hi]["du_rms_v"] / per[k][lo]["du_rms_v"] for k in KEYS}
    numbers = {"levels_counts": list(NOISE_LEVELS), "seeds": list(NOISE_SEEDS), "rows": per,
               "tfilter_reduction_at_max_noise_pct": red, "du_rms_growth_0_to_max": growth,
               "tpole": TPOLE, "step": NOISE_STEP}
    quiet = min(KEYS, key=lambda k: per[k][hi]["du_rms_v"])
    paper3 = ("pid", "gpc", "lqmpc")
    calm = min(paper3, key=lambda k: growth[k])
    same_nominal = abs(gt[lo]["tracking_rms_rad"] / g[lo]["tracking_rms_rad"] - 1) < 0.01
    comment = (
        f"From 0 to {hi} counts of noise the RMS voltage increment of GPC grows {growth['gpc']:.1f}-fold "
        f"({g[lo]['du_rms_v']:.2f} -> {g[hi]['du_rms_v']:.2f} V) and its electrical energy from "
        f"{g[lo]['electrical_energy_j']:.2f} to {g[hi]['electrical_energy_j']:.2f} J; with the T-filter "
        f"(T = 1 - {TPOLE:g} z^-1) {growth['gpc-t']:.1f}-fold ({gt[lo]['du_rms_v']:.2f} -> "
        f"{gt[hi]['du_rms_v']:.2f} V, {gt[hi]['electrical_energy_j']:.2f} J). At {hi} counts the T-filter "
        f"{'cuts' if red['du_rms_v'] > 0 else 'raises'} GPC's input activity by {abs(red['du_rms_v']):.0f} %, its "
        f"energy by {abs(red['electrical_energy_j']):.0f} % and the noise-induced wheel motion by "
        f"{abs(red['deviation_from_noise_free_rms_rad']):.0f} %; the noise-free tracking RMS is "
        f"{1e3 * g[lo]['tracking_rms_rad']:.1f} mrad without and {1e3 * gt[lo]['tracking_rms_rad']:.1f} mrad with it"
        + (" (the nominal loop is unchanged, as the T-filter design intends)" if same_nominal else "")
        + f". Of the paper's three laws, the input activity of {LABELS[calm]} grows least "
        f"({per[calm][lo]['du_rms_v']:.3f} -> {per[calm][hi]['du_rms_v']:.3f} V); "
        + ", ".join(f"{LABELS[k]} {per[k][lo]['du_rms_v']:.3f} -> {per[k][hi]['du_rms_v']:.3f} V"
                    for k in KEYS if k not in (calm, "gpc", "gpc-t"))
        + f"; the quietest input at {hi} counts is {LABELS[quiet]}'s. Without noise GPC already chatters on the "
        f"count quantisation (total variation of u {g[lo]['u_total_variation_v']:.0f} V a wheel, "
        f"{gt[lo]['u_total_variation_v']:.0f} V with the T-filter)"
        + ("; so the paper's remark that a T-filter was not needed (smooth floor, integrator in the law) does "
           "not carry over to quantised, noisy odometers." if red["du_rms_v"] > 50 else "."))
    return _result("beyond_noise", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- c. stiction
def stiction_keys(on: bool, amplitude: float | None = None) -> dict:
    """Run keys of the stiction section: static friction on or off, a small step of ``amplitude`` [rad]."""
    k = {"friction.stiction": bool(on), **{f"setpoint.{n}": v for n, v in STICTION_STEP.items()}}
    if amplitude is not None:
        k["setpoint.amplitude"] = float(amplitude)
    return k


def stiction_plant(on: bool) -> MujocoPlant:
    """The MuJoCo robot with (``on``) or without static friction above the Coulomb friction."""
    return build_plant(rundef("pid", **stiction_keys(on)))


def step_run(key: str, amplitude: float, plant: MujocoPlant) -> Trace:
    """Controller ``key`` on a small step of ``amplitude`` [rad] at t0 = 0.5 s (3.5 s in all) on ``plant``
    (a :func:`stiction_plant`)."""
    return simulate(rundef(key, **stiction_keys(plant.params.friction.stiction, amplitude)), plant=plant)


def step_metrics_counts(tr: Trace, plant: MujocoPlant) -> dict:
    """Small-step metrics of the left wheel in odometer counts."""
    q = _count(plant)
    t0 = STICTION_STEP["t0"]
    e = (tr.ref[:, 0] - tr.y[:, 0]) / q
    inside = np.flatnonzero((np.abs(e) <= REACH_COUNTS) & (tr.t >= t0 - 1e-9))
    rest = tr.t >= tr.t[-1] - REST_WINDOW
    return {"final_error_counts": float(e[-1]),
            "final_true_error_counts": float((tr.ref[-1, 0] - tr.theta[-1, 0]) / q),
            "time_to_2_counts_s": float(tr.t[inside[0]] - t0) if inside.size else None,
            "rest_reversals": _reversals(tr.counts[rest, 0]),
            "rest_count_span": int(np.ptp(tr.counts[rest, 0])),
            "rest_voltage_rms_v": _rms(tr.voltage[rest, 0]),
            "final_terminal_voltage_v": float(tr.voltage[-1, 0]), "final_controller_output_v": float(tr.u[-1, 0])}


def stiction(figdir: Path) -> dict:
    """c. Static friction (1.5 x Coulomb) against small steps, with and without it."""
    fname = "beyond_c_stiction.png"
    title = "Beyond the paper (c) — stiction and small steps (left wheel, odometer counts)"
    plants = {"off": stiction_plant(False), "on": stiction_plant(True)}
    q = _count(plants["off"])
    runs = {s: {f"{a:g}": {k: step_run(k, a, pl) for k in KEYS} for a in STICTION_AMPLITUDES}
            for s, pl in plants.items()}
    rows = {s: {a: {k: step_metrics_counts(tr, plants[s]) for k, tr in ra.items()} for a, ra in rs.items()}
            for s, rs in runs.items()}

    show = f"{STICTION_AMPLITUDES[len(STICTION_AMPLITUDES) // 2]:g}"
    fig, axs = plt.subplots(1, 3, figsize=(16, 5.6))
    ax = axs[0]
    for k in KEYS:
        for s, ls in (("off", "--"), ("on", "-")):
            tr = runs[s][show][k]
            ax.plot(tr.t, tr.counts[:, 0], color=COLORS[k], ls=ls, lw=1.2 if s == "on" else 0.9,
                    label=f"{LABELS[k]}, stiction {s}")
    tr = runs["off"][show]["pid"]
    ax.plot(tr.t, tr.ref[:, 0] / q, "k:", lw=1, label="set point")
    _style(ax, "time [s]", "odometer [counts]", loc="lower right")
    ax.legend(fontsize=6.5, ncol=2, loc="lower right")
    ax.set_title(f"(a) {show} rad step ({float(show) / q:.0f} counts)", fontsize=10)
    amps = np.array(STICTION_AMPLITUDES)
    w = 0.8 / (2 * len(KEYS))
    for i, k in enumerate(KEYS):
        for j, s in enumerate(("off", "on")):
            x = np.arange(len(amps)) + (2 * i + j - len(KEYS)) * w + w / 2
            fe = [abs(rows[s][f"{a:g}"][k]["final_error_counts"]) for a in amps]
            rv = [rows[s][f"{a:g}"][k]["rest_reversals"] for a in amps]
            kw = {"color": COLORS[k], "alpha": 1.0 if s == "on" else 0.45, "width": w,
                  "label": f"{LABELS[k]}, {s}", "hatch": None if s == "on" else "//"}
            axs[1].bar(x, fe, **kw)
            axs[2].bar(x, rv, **kw)
    for ax, yl, ttl in ((axs[1], "|final error| [counts]", "(b) final error at t = 3.5 s"),
                        (axs[2], f"reversals in the last {REST_WINDOW:g} s", "(c) limit cycling at rest")):
        ax.set_xticks(np.arange(len(amps)), [f"{a:g} rad" for a in amps])
        _style(ax, "step", yl, legend=False)
        ax.axhline(REACH_COUNTS, color="k", lw=0.8, ls=":") if ax is axs[1] else None
        ax.set_title(ttl, fontsize=10)
    axs[1].set_yscale("symlog", linthresh=1.0)
    h, lab = axs[2].get_legend_handles_labels()
    fig.legend(h, lab, loc="lower center", ncol=len(KEYS), fontsize=7.5, frameon=False)
    fig.tight_layout(rect=(0, 0.1, 1, 0.93))
    _save(fig, figdir, fname, title)

    def worst(s, k):
        return max(abs(rows[s][f"{a:g}"][k]["final_error_counts"]) for a in amps)

    numbers = {"amplitudes_rad": list(STICTION_AMPLITUDES), "count_rad": q, "rows": rows,
               "friction": {"static_ratio": plants["on"].params.friction.static_ratio,
                            "stribeck_speed_rad_s": plants["on"].params.friction.stribeck_speed,
                            "coulomb_torque_nm": plants["on"].params.friction.coulomb_torque(
                                plants["on"].params.motor),
                            # Voltage whose stall torque Km U / R equals the static friction (the 0.66 V
                            # compensation is the Coulomb friction's).
                            "breakaway_voltage_v": plants["on"].params.friction.static_ratio
                            * plants["on"].params.friction.compensation_v},
               "worst_final_error_counts": {s: {k: worst(s, k) for k in KEYS} for s in plants},
               "reach_counts": REACH_COUNTS, "rest_window_s": REST_WINDOW}
    wf = numbers["worst_final_error_counts"]
    on, off = rows["on"][show], rows["off"][show]

    def t2(v):
        return "never" if v is None else f"{v:.2f} s"

    ok = [k for k in KEYS if wf["on"][k] <= REACH_COUNTS]
    stalls = {k: [f"{a:g}" for a in amps if rows["on"][f"{a:g}"][k]["time_to_2_counts_s"] is None] for k in KEYS}
    stalls = {k: v for k, v in stalls.items() if v}
    hunts = {k: [f"{a:g}" for a in amps if rows["on"][f"{a:g}"][k]["rest_reversals"] >= 10
                 and rows["on"][f"{a:g}"][k]["rest_count_span"] >= 2] for k in KEYS}
    hunts = {k: v for k, v in hunts.items() if v}
    calmer = [k for k in KEYS if on[k]["rest_reversals"] < off[k]["rest_reversals"] / 2]
    lq_stall = "lqmpc" in stalls and "lqmpc-mimo" in stalls
    comment = (
        f"With static friction {numbers['friction']['static_ratio']:g} times the Coulomb friction, the worst final "
        "error over the three steps becomes "
        + ", ".join(f"{LABELS[k]} {wf['off'][k]:.1f} -> {wf['on'][k]:.1f} counts" for k in KEYS)
        + f" (stiction off -> on). On the {show} rad step: "
        + "; ".join(f"{LABELS[k]} within 2 counts after {t2(off[k]['time_to_2_counts_s'])} -> "
                    f"{t2(on[k]['time_to_2_counts_s'])}, {off[k]['rest_reversals']} -> {on[k]['rest_reversals']} "
                    f"reversals at rest" for k in KEYS)
        + ". " + (f"Within {REACH_COUNTS:g} counts at the end of every step with stiction: "
                  f"{', '.join(LABELS[k] for k in ok)}. " if ok else "No law ends every step within 2 counts. ")
        + ("Never within 2 counts with stiction: "
           + "; ".join(f"{LABELS[k]} ({', '.join(v)} rad)" for k, v in stalls.items()) + ". " if stalls else "")
        + ("Limit cycling with stiction (>= 10 reversals over >= 2 counts at rest): "
           + "; ".join(f"{LABELS[k]} ({', '.join(v)} rad)" for k, v in hunts.items()) + ". " if hunts else "")
        + (f"Stiction halves or better the quantisation limit cycle of {', '.join(LABELS[k] for k in calmer)} on the "
           f"{show} rad step. " if calmer else "")
        + ((f"The LQMPC laws' disturbance estimate is the mismatch of an independent model (Eqs. 30-31) that moves "
            f"with any voltage: on the {show} rad step their terminal voltage ends at "
            f"{on['lqmpc']['final_terminal_voltage_v']:.2f} V (controller "
            f"{on['lqmpc']['final_controller_output_v']:.3f} V plus the feedforward), below the "
            f"{numbers['friction']['breakaway_voltage_v']:.2f} V that overcomes the static friction, so the wheel "
            + (f"creeps ({on['lqmpc']['rest_count_span']} counts in the last {REST_WINDOW:g} s) instead of breaking "
               "away." if on["lqmpc"]["rest_count_span"] > 0 else "stays stuck."))
           if lq_stall and on["lqmpc"]["final_terminal_voltage_v"] < numbers["friction"]["breakaway_voltage_v"]
           else ""))
    return _result("beyond_stiction", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- d. path tracking
def path_run(key: str, path_key: str, plant: MujocoPlant, record_bodies: bool = False):
    """Controller ``key`` along path ``path_key``; returns (trace, set points)."""
    tr = simulate(rundef(key, **{"setpoint.kind": "path", "setpoint.path": path_key, "setpoint.t0": PATH_T0}),
                  plant=plant, record_bodies=record_bodies)
    return tr, tr.plan


def path_cte(tr: Trace, sp: paths.PathSetpoints) -> np.ndarray:
    """Cross-track error [m] of the frame along the run (for the figure; its RMS and max are pose_metrics')."""
    return paths.cross_track_error(sp.path, (tr.pose - tr.pose[0])[:, :2], s_hint=sp.s)


def path_metrics(tr: Trace, sp: paths.PathSetpoints) -> dict:
    """The run's pose metrics (:func:`wmr_sim.run.simulate.pose_metrics`, in mm) and its wheel-level figures."""
    pm = pose_metrics(tr)
    moving = (tr.t >= sp.t_start) & (tr.t <= sp.t_end)
    err = tr.ref - tr.theta
    return {"cross_track_rms_mm": 1e3 * pm["cross_track_rms_m"], "cross_track_max_mm": 1e3 * pm["cross_track_max_m"],
            "final_position_error_mm": 1e3 * pm["final_position_error_m"],
            "final_heading_error_deg": pm["final_heading_error_deg"],
            "wheel_tracking_rms_rad": _rms(err),
            "mean_lag_while_moving_mm": 1e3 * sp.wheel_radius * float(np.mean(err[moving])),
            "du_rms_v": _rms(np.diff(tr.u, axis=0)),
            "electrical_energy_j": float(np.sum(tr.energy[-1])),
            "peak_terminal_voltage_v": float(np.max(np.abs(tr.voltage))),
            "peak_slip_rad": float(np.max(np.abs(tr.theta - tr.y))),
            "duration_s": float(tr.t[-1])}


def path_tracking(figdir: Path, recdir: Path | None = None) -> dict:
    """d. Figure-eight and rounded square tracked by each controller; recordings into ``recdir`` if given."""
    fname = "beyond_d_paths.png"
    title = "Beyond the paper (d) — path tracking on the MuJoCo robot"
    from wmr_sim.recording import record_trace

    plant = build_plant(rundef("pid"))
    runs, rows, recs, sps = {}, {}, [], {}
    for pk in PATHS:
        runs[pk], rows[pk] = {}, {}
        for k in KEYS:
            tr, sp = path_run(k, pk, plant, record_bodies=recdir is not None)
            sps[pk] = sp
            runs[pk][k] = tr
            rows[pk][k] = path_metrics(tr, sp)
            if recdir is not None:
                path = Path(recdir) / f"path_{pk}_{k}.rrd"
                record_trace(path, tr, plant, name=f"path-{pk}-{k}")
                recs.append(f"{Path(recdir).name}/{path.name}")
                rows[pk][k]["recording"] = recs[-1]

    fig, axs = plt.subplots(2, 2, figsize=(13, 10), gridspec_kw={"height_ratios": [1.5, 1]})
    for j, pk in enumerate(PATHS):
        sp = sps[pk]
        ax = axs[0, j]
        ax.plot(sp.path.x, sp.path.y, "k-", lw=3, alpha=0.25, label="path")
        for k, tr in runs[pk].items():
            p = tr.pose - tr.pose[0]
            ax.plot(p[:, 0], p[:, 1], color=COLORS[k], lw=1.0,
                    label=f"{LABELS[k]} (RMS {rows[pk][k]['cross_track_rms_mm']:.1f} mm)")
        ax.plot([0], [0], "ko", ms=4)
        ax.set_aspect("equal")
        _style(ax, "x [m]", "y [m]", loc="best")
        ax.set_title(f"({'ab'[j]}) {sp.path.name}: {sp.path.length:.2f} m in "
                     f"{sp.t_end - sp.t_start:.1f} s", fontsize=10)
        ax = axs[1, j]
        for k, tr in runs[pk].items():
            ax.plot(tr.t, 1e3 * path_cte(tr, sp), color=COLORS[k], lw=1.0, label=LABELS[k])
        _style(ax, "time [s]", "cross-track error [mm] (+: left)", legend=False)
        ax.set_title(f"({'cd'[j]}) cross-track error, {pk}", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    _save(fig, figdir, fname, title)

    numbers = {"paths": {pk: {"name": sps[pk].path.name, "length_m": sps[pk].path.length,
                              "motion_s": sps[pk].t_end - sps[pk].t_start,
                              "max_rim_speed_m_s": sps[pk].max_rim_speed,
                              "max_rim_accel_m_s2": sps[pk].max_rim_accel,
                              "max_curvature_per_m": float(np.max(np.abs(sps[pk].path.curvature)))}
                         for pk in PATHS},
               "limits": PATH_LIMITS, "rows": rows}
    parts = []
    for pk in PATHS:
        rr = rows[pk]
        order = sorted(KEYS, key=lambda k: rr[k]["cross_track_rms_mm"])
        parts.append(
            f"{pk} ({sps[pk].path.length:.2f} m): cross-track RMS "
            + ", ".join(f"{LABELS[k]} {rr[k]['cross_track_rms_mm']:.1f}" for k in order)
            + f" mm (max {min(rr[k]['cross_track_max_mm'] for k in KEYS):.1f} to "
            f"{max(rr[k]['cross_track_max_mm'] for k in KEYS):.1f} mm), "
            f"final position error {min(rr[k]['final_position_error_mm'] for k in KEYS):.0f}-"
            f"{max(rr[k]['final_position_error_mm'] for k in KEYS):.0f} mm, energy "
            f"{min(rr[k]['electrical_energy_j'] for k in KEYS):.1f}-"
            f"{max(rr[k]['electrical_energy_j'] for k in KEYS):.1f} J")
    e8 = rows["eight"]
    lag = {k: e8[k]["mean_lag_while_moving_mm"] for k in ("pid", "gpc", "lqmpc")}
    mpc_lag_more = min(lag["gpc"], lag["lqmpc"]) > lag["pid"]
    mpc_smoother = max(e8["gpc"]["du_rms_v"], e8["lqmpc"]["du_rms_v"]) < e8["pid"]["du_rms_v"]
    coup = {pk: rows[pk]["lqmpc-mimo"]["cross_track_rms_mm"] / rows[pk]["lqmpc"]["cross_track_rms_mm"]
            for pk in PATHS}
    spread = max(100 * (max(rows[pk][k]["electrical_energy_j"] for k in KEYS)
                        / min(rows[pk][k]["electrical_energy_j"] for k in KEYS) - 1) for pk in PATHS)
    comment = (
        "; ".join(parts) + ". "
        f"While moving on the figure-eight, the wheels lag their set points on average by {lag['pid']:.1f} mm (PID), "
        f"{lag['gpc']:.1f} mm (GPC) and {lag['lqmpc']:.1f} mm (LQMPC) of rim"
        + (" (the predictive laws lag a moving set point more than the PID"
           + (f", with smoother inputs: RMS of Δu {e8['gpc']['du_rms_v']:.3f} / {e8['lqmpc']['du_rms_v']:.3f} V "
              f"against {e8['pid']['du_rms_v']:.3f} V)" if mpc_smoother else ")")
           if mpc_lag_more else "")
        + "; where the two wheels lag by different amounts the robot turns off the path. "
        + "The coupled LQMPC's cross-track RMS is "
        + ", ".join(f"{100 * (1 - v):.0f} % {'below' if v < 1 else 'above'} the decoupled LQMPC's on the {pk}"
                    if abs(1 - v) >= 0.005 else f"equal to the decoupled LQMPC's on the {pk}"
                    for pk, v in coup.items())
        + f". Electrical energy differs by at most {spread:.0f} % between the controllers on a path"
        + (" (the anticipation that saves energy on a step buys little when the energy goes into motion and "
           "friction)." if spread < 10 else "."))
    numbers["coupled_over_decoupled_lqmpc_cte_rms"] = coup
    numbers["energy_spread_pct"] = spread
    return _result("beyond_paths", figdir, fname, title, numbers, comment, recordings=recs)


SECTIONS = (one_wheel_disturbance, noise_tfilter, stiction, path_tracking)


# ----------------------------------------------------------------------------- report section
def beyond_section(out_dir: Path, rrd: bool) -> tuple[list[str], dict]:
    """Run every section; write figures to ``out_dir/figures`` and recordings to ``out_dir/recordings``.

    Returns the markdown lines of the report's "## Beyond the paper" section and the
    results (one dict per section, keyed by section id; figure and recording paths
    relative to ``out_dir``).
    """
    out_dir = Path(out_dir)
    figdir = out_dir / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    recdir = out_dir / "recordings" if rrd else None
    if recdir is not None:
        recdir.mkdir(parents=True, exist_ok=True)
    secs = [one_wheel_disturbance(figdir), noise_tfilter(figdir), stiction(figdir), path_tracking(figdir, recdir)]
    res = {s["id"]: {k: v for k, v in s.items() if k != "id"} for s in secs}
    a, b, c, d = secs
    L = ["## Beyond the paper", "",
         "The paper's conclusion names what its design leaves out: the coupling of the wheels (one SISO law "
         "per motor), a T-filter against measurement noise, stiction (measured, not modelled) and trajectory "
         "tracking (future work). Each is tested here on the MuJoCo robot with the paper's three controllers "
         f"(paper tuning, one law per wheel), the GPC with a T-filter T = 1 - {TPOLE:g} z^-1, and one coupled "
         "LQ-MPC for both wheels (`lqmpc-mimo`, default heading weight and input-disturbance observer). Friction feedforward 0.66 V as everywhere.",
         ""]

    # a.
    an = a["numbers"]
    L += [f"### {a['title']}", "",
          f"A {STRAIGHT_M:g} m straight move (trapezoidal profile, rim speed <= {V_MAX:g} m/s, acceleration <= "
          f"{A_MAX:g} m/s²), with a braking torque on the left wheel only (external torque on its joint): "
          + "; ".join(d_["text"] for d_ in DISTURBANCES.values())
          + ". Heading error = frame yaw (should stay 0); lateral drift = frame y; distance error = frame x minus "
            "r times the mean wheel set point.", ""]
    for sc in DISTURBANCES:
        L += [f"**{sc}** ({DISTURBANCES[sc]['text']}):", ""]
        L += _table(["controller", "max heading error [deg]", "final heading [deg]", "max lateral drift [mm]",
                     "final lateral drift [mm]", "max distance error [mm]", "final distance error [mm]",
                     "energy [J]"],
                    [[LABELS[k], _f(r_["max_heading_error_deg"], ".2f"), _f(r_["final_heading_error_deg"], "+.2f"),
                      _f(r_["max_lateral_drift_mm"], ".1f"), _f(r_["final_lateral_drift_mm"], "+.1f"),
                      _f(r_["max_distance_error_mm"], ".1f"), _f(r_["final_distance_error_mm"], "+.1f"),
                      _f(r_["electrical_energy_j"], ".2f")] for k, r_ in an["rows"][sc].items()])
        L += [""]
    L += ["Coupled LQ-MPC with the paper's output-disturbance observer, heading weight w_h on the friction "
          "patch (w_h = 0: two SISO laws):", ""]
    L += _table(["w_h"] + list(an["wh_sweep_patch"]),
                [["max heading error [deg]"] + [_f(v["max_heading_error_deg"], ".2f")
                                               for v in an["wh_sweep_patch"].values()],
                 ["max lateral drift [mm]"] + [_f(v["max_lateral_drift_mm"], ".1f")
                                               for v in an["wh_sweep_patch"].values()]])
    L += ["", f"![{a['title']}]({a['file']})", "", a["comment"], ""]

    # b.
    bn = b["numbers"]
    L += [f"### {b['title']}", "",
          f"The 1 rad step of Table 4 ({NOISE_STEP['duration']:g} s) with Gaussian noise of standard deviation "
          f"{', '.join(f'{x:g}' for x in NOISE_LEVELS)} counts added to each odometer reading before it is "
          f"rounded to a count, seeds {', '.join(str(s) for s in NOISE_SEEDS)} (the same draws for every controller; "
          "numbers are the mean over the seeds). Input activity: RMS of the controller-output increments Δu; "
          "tracking: RMS of set point minus the TRUE wheel angle; noise-induced motion: RMS of the true wheel "
          "angle minus that of the noise-free run.", ""]
    hdr = ["controller"] + [f"RMS Δu [V] @ {x:g}" for x in NOISE_LEVELS] + \
          [f"energy [J] @ {x:g}" for x in NOISE_LEVELS] + [f"tracking RMS [mrad] @ {x:g}" for x in NOISE_LEVELS]
    L += _table(hdr, [[LABELS[k]] + [_f(bn["rows"][k][f"{x:g}"]["du_rms_v"], ".3f") for x in NOISE_LEVELS]
                      + [_f(bn["rows"][k][f"{x:g}"]["electrical_energy_j"], ".2f") for x in NOISE_LEVELS]
                      + [_f(1e3 * bn["rows"][k][f"{x:g}"]["tracking_rms_rad"], ".1f") for x in NOISE_LEVELS]
                      for k in KEYS])
    L += ["", f"![{b['title']}]({b['file']})", "", b["comment"], ""]

    # c.
    cn = c["numbers"]
    fr = cn["friction"]
    L += [f"### {c['title']}", "",
          f"Static friction {fr['static_ratio']:g} times the Coulomb friction ({fr['coulomb_torque_nm']:.4f} N m), "
          f"decaying as exp(-(w / {fr['stribeck_speed_rad_s']:g} rad/s)^2) (the paper measured stiction but did "
          "not model it). Steps of " + ", ".join(f"{x:g}" for x in STICTION_AMPLITUDES)
          + f" rad at t0 = {STICTION_STEP['t0']:g} s, {STICTION_STEP['duration']:g} s in all; left wheel; one count "
          f"is {1e3 * cn['count_rad']:.2f} mrad. Reached: first time within {REACH_COUNTS:g} counts; reversals: "
          f"changes of direction of the count in the last {REST_WINDOW:g} s.", ""]
    rows_c = []
    for amp in STICTION_AMPLITUDES:
        for k in KEYS:
            o, n_ = cn["rows"]["off"][f"{amp:g}"][k], cn["rows"]["on"][f"{amp:g}"][k]
            rows_c.append([f"{amp:g}", LABELS[k],
                           f"{o['final_error_counts']:+.1f} / {n_['final_error_counts']:+.1f}",
                           f"{_f(o['time_to_2_counts_s'], '.2f')} / {_f(n_['time_to_2_counts_s'], '.2f')}",
                           f"{o['rest_reversals']} / {n_['rest_reversals']}",
                           f"{o['rest_count_span']} / {n_['rest_count_span']}"])
    L += _table(["step [rad]", "controller", "final error [counts] off / on", "time to 2 counts [s] off / on",
                 "reversals at rest off / on", "count span at rest off / on"], rows_c)
    L += ["", f"![{c['title']}]({c['file']})", "", c["comment"], ""]

    # d.
    dn = d["numbers"]
    L += [f"### {d['title']}", "",
          "Paths from `wmr_sim.paths`, placed at the robot's rest pose; velocity profile: faster rim <= "
          f"{PATH_LIMITS['v_max']:g} m/s, its tangential acceleration <= {PATH_LIMITS['a_max']:g} m/s², lateral "
          f"acceleration <= {PATH_LIMITS['a_lat']:g} m/s²; wheel set points by differential-drive inverse kinematics "
          "(r and b from the model), 10 ms samples, so the predictive laws see the path n_a = 18 samples ahead. "
          "Cross-track error: distance of the frame (wheel-axle midpoint) to the path polyline, + to the left.", ""]
    for pk, info in dn["paths"].items():
        L += [f"**{info['name']}**: {info['length_m']:.3f} m in {info['motion_s']:.2f} s, peak curvature "
              f"{info['max_curvature_per_m']:.1f} /m, peak rim speed {info['max_rim_speed_m_s']:.3f} m/s, peak rim "
              f"acceleration {info['max_rim_accel_m_s2']:.2f} m/s² (bound {PATH_LIMITS['a_max']:g} m/s², the part "
              "from curvature change included).", ""]
        L += _table(["controller", "cross-track RMS [mm]", "cross-track max [mm]", "final position error [mm]",
                     "final heading error [deg]", "wheel tracking RMS [rad]", "energy [J]", "peak voltage [V]"]
                    + (["recording"] if rrd else []),
                    [[LABELS[k], _f(r_["cross_track_rms_mm"], ".1f"), _f(r_["cross_track_max_mm"], ".1f"),
                      _f(r_["final_position_error_mm"], ".1f"), _f(r_["final_heading_error_deg"], "+.2f"),
                      _f(r_["wheel_tracking_rms_rad"], ".3f"), _f(r_["electrical_energy_j"], ".2f"),
                      _f(r_["peak_terminal_voltage_v"], ".2f")] + ([f"`{r_['recording']}`"] if rrd else [])
                     for k, r_ in dn["rows"][pk].items()])
        L += [""]
    L += [f"![{d['title']}]({d['file']})", "", d["comment"], ""]
    if rrd:
        L += ["Replay a run in the rerun viewer: `wmr-sim replay recordings/path_eight_gpc.rrd`.", ""]
    return L, res


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(description="Run the 'Beyond the paper' experiments (issue 6).")
    ap.add_argument("out", nargs="?", default="out")
    ap.add_argument("--no-rrd", action="store_true")
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    lines, _ = beyond_section(Path(a.out), rrd=not a.no_rrd)
    (Path(a.out) / "beyond.md").write_text("\n".join(lines) + "\n")
    print(f"wrote {Path(a.out) / 'beyond.md'} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
