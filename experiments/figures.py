"""The paper's figures, each reproduced by running the simulations it shows.

One function per figure (or pair of figures), ``fig_xx(figdir) -> dict``: it runs
the closed loops, saves a PNG into ``figdir`` (matplotlib, Agg backend, titled
with the paper figure it reproduces) and returns::

    {"id": "fig11", "file": "figures/fig11_gpc_ny.png", "title": ...,
     "numbers": {... every number a report would quote ...},
     "comment": "one or two sentences on the agreement with the paper, computed from the numbers"}

``file`` is relative to ``figdir``'s parent (the report directory). ``ALL`` lists
the functions in report order. Nothing is typed in: every curve and number comes
from a run; the paper's values appear only as the reference they are compared
with (:mod:`experiments.paper`, the controllers' paper defaults). Runs are
deterministic (no noise, no random numbers), so two calls give identical numbers.
Undefined values (a settling time of a response that never settles, an infinite
gain margin) are ``None``, never nan.

Plants: the linear black-box model of Eq. (5) (:class:`~wmr_sim.plants.LinearPlant`)
and the MuJoCo multibody robot (:class:`~wmr_sim.plants.MujocoPlant`), one fresh
plant per figure. Step responses: 1 rad at t0 = 1 s, 4 s in all, 100 Hz, unless
the figure says otherwise.

Run them all: ``python -m experiments.figures [OUTDIR]`` (default ``out``).

References
----------
Huynh, Verlinden, Vande Wouwer (2017), "Comparative Application of Model
Predictive Control Strategies to a Wheeled Mobile Robot", J. Intell. Robot.
Syst., Figs. 5-23.
"""
from __future__ import annotations

import functools
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import control as ct  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import controllers  # noqa: E402
from controllers.models import K_PAPER, TAU_PAPER, black_box_tf, discretise  # noqa: E402
from wmr_sim.identify import SAMPLE_PERIOD, identify  # noqa: E402
from wmr_sim.loop import Trace  # noqa: E402
from wmr_sim.run import PAPER_STEP, TS, RunDef, build_plant, simulate  # noqa: E402
from wmr_sim.run.simulate import STEP_METRICS  # noqa: E402
from wmr_sim.metrics import overshoot_pct, step_metrics  # noqa: E402
from wmr_sim.store import jsonable  # noqa: E402

from .paper import CONTROLLER_LABELS, MCAS_ROWS_NC40, PID_PHASE_MARGIN_DEG, TABLE4  # noqa: E402

__all__ = ["ALL", "fig05_06", "fig08", "fig09", "fig10", "fig11", "fig12", "fig13", "fig14", "fig15",
           "fig16", "fig17", "fig18", "fig19", "fig20", "fig21", "fig22", "fig23", "run_all"]

#: The 1 rad step of Table 4 and Figs. 9, 15, 19, 22, 23 (its one home: wmr_sim.setpoints.PAPER_STEP).
STEP = PAPER_STEP
#: Ramp set point of Figs. 17 and 20 (the paper gives no numbers): 2 rad/s from t0 = 1 s up to 5 rad, then held.
RAMP = {"slope": 2.0, "t0": 1.0, "amplitude": 5.0, "duration": 6.0}
#: Paper tunings (section 5.2 and 6.2), as the controllers' defaults hold them.
GPC_PAPER = controllers.defaults("gpc")
LQMPC_PAPER = controllers.defaults("lqmpc")
#: "Nearly identical" responses (Figs. 9, 15, 19): RMS difference below this [rad] on the 1 rad step
#: (the MuJoCo acceptance band of the Table 4 checks).
RMS_IDENTICAL_RAD = 0.03
#: "Without overshoot" on the quantised odometers: at most this many counts past the set point (the
#: set point need not fall on a count, so one count is resolution, two the band of the MuJoCo checks).
OVERSHOOT_COUNTS_SMOOTH = 2.0
DPI = 110
COLORS = {"pid": "tab:red", "gpc": "tab:blue", "lqmpc": "tab:green"}


# ----------------------------------------------------------------------------- helpers
def _result(fid: str, figdir: Path, fname: str, title: str, numbers: dict, comment: str) -> dict:
    return {"id": fid, "file": f"{Path(figdir).name}/{fname}", "title": title,
            "numbers": jsonable(numbers), "comment": comment}


def _save(fig, figdir: Path, fname: str, title: str) -> None:
    fig.suptitle(title, fontsize=12, fontweight="bold")
    fig.savefig(Path(figdir) / fname, dpi=DPI)
    plt.close(fig)


def _style(ax, xlabel: str, ylabel: str, legend: bool = True, loc: str = "best") -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.35)
    if legend:
        ax.legend(loc=loc, fontsize=8)


def rundef(name: str, params: dict | None = None, plant: str = "linear", **setpoint) -> RunDef:
    """The run of a figure: controller ``name`` (paper tuning updated by ``params``) on ``plant``,
    the paper's step unless ``setpoint`` keys (``amplitude``, ``t0``, ``duration``, ``kind``, ...) say otherwise."""
    keys = {"controller": name, "plant.kind": plant}
    keys.update({f"{name}.{k}": v for k, v in (params or {}).items()})
    keys.update({f"setpoint.{k}": v for k, v in setpoint.items()})
    return RunDef.from_keys(keys, where="figures")


def _run(name: str, params: dict | None = None, plant: str = "linear", *, on=None, **setpoint) -> Trace:
    """Closed loop of :func:`rundef` (on the already built plant ``on``, if given)."""
    return simulate(rundef(name, params, plant, **setpoint), plant=on)



def _metrics(tr: Trace, t0: float = STEP["t0"], wheel: int = 0) -> dict:
    """The step metrics of one wheel (:func:`wmr_sim.metrics.step_metrics`, as Table 4 reports them)."""
    m = step_metrics(tr.t, tr.ref[:, wheel], tr.y[:, wheel], tr.u[:, wheel], t0)
    return {k: m[k] for k in STEP_METRICS}


def _rms(a) -> float:
    a = np.asarray(a, dtype=float)
    return float(np.sqrt(np.mean(a * a)))


def _rad_per_count(tr: Trace) -> float:
    """Wheel angle of one odometer count [rad], read off a MuJoCo trace (y = counts * resolution)."""
    c = tr.counts[:, 0]
    nz = np.flatnonzero(c)
    return float(tr.y[nz[-1], 0] / c[nz[-1]]) if nz.size else float("nan")


def _monotone(v, increasing: bool = True) -> bool:
    d = np.diff(np.asarray(v, dtype=float))
    return bool(np.all(d >= -1e-12) if increasing else np.all(d <= 1e-12))


def _fmt_list(v, fmt: str = ".2f") -> str:
    return ", ".join("-" if x is None or not np.isfinite(x) else format(x, fmt) for x in v)


# ----------------------------------------------------------------------------- Figs. 5-6
def fig05_06(figdir: Path) -> dict:
    """Figs. 5-6: identification staircase at 50 Hz and the first-order fit of the 10 -> 11 V step."""
    fname = "fig05_06_identification.png"
    title = "Figs. 5-6 — Identification: successive 1 V steps (50 Hz) and fit of the 10 → 11 V step"
    res = identify(build_plant(RunDef.from_keys({"plant.kind": "mujoco"})))
    tr = res.trace
    ts = tr.ts
    t = tr.t
    speed = np.diff(tr.y, axis=0) / ts          # finite difference of the odometer angle [rad/s]
    tmid = t[1:] - ts / 2                       # the mean speed over [t_{k-1}, t_k], at the midpoint

    # The 10 -> 11 V step of the left wheel (Fig. 6).
    fit = next(s for s in res.per_step
               if s["wheel"] == "left" and abs(s["u_from_v"] - 10.0) < 1e-9 and abs(s["u_to_v"] - 11.0) < 1e-9)
    k0 = int(np.flatnonzero(np.abs(tr.u[:, 0] - fit["u_to_v"]) < 1e-9)[0])
    change = np.flatnonzero(np.abs(np.diff(tr.u[k0:, 0])) > 1e-9)
    k1 = k0 + int(change[0]) + 1 if change.size else len(t) - 1   # last sample of the level
    K, tau, w0, du = fit["K"], fit["tau"], fit["w0_rad_s"], fit["du_effective_v"]

    def theta_fit(s):  # integral of w0 + K du (1 - exp(-s / tau)), Eq. (4), from the step instant
        s = np.asarray(s, dtype=float)
        return w0 * s + K * du * (s - tau * (1.0 - np.exp(-s / tau)))

    kk = np.arange(k0 + 1, k1 + 1)
    w_meas = (tr.y[kk, 0] - tr.y[kk - 1, 0]) / ts
    w_model = (theta_fit(t[kk] - t[k0]) - theta_fit(t[kk - 1] - t[k0])) / ts
    fit_rms = _rms(w_meas - w_model)
    rise_w = K * du

    fig, axs = plt.subplots(2, 2, figsize=(12, 8))
    ax = axs[0, 0]
    ax.step(t, tr.u[:, 0], where="post", color="k", label="staircase (above friction compensation)")
    ax.step(t, tr.voltage[:, 0], where="post", color="tab:orange", label="terminal voltage, left (+0.66 V, ≤ 12 V)")
    _style(ax, "time [s]", "voltage [V]", loc="upper left")
    ax.set_title("(a) Fig. 5: voltage steps of 1 V, 0 → 12 V", fontsize=10)
    ax = axs[0, 1]
    ax.plot(tmid, speed[:, 0], color="tab:blue", lw=0.9, label="left wheel")
    ax.plot(tmid, speed[:, 1], color="tab:green", lw=0.9, ls="--", label="right wheel")
    _style(ax, "time [s]", "speed [rad/s]", loc="upper left")
    ax.set_title(f"(b) Fig. 5: measured speed (odometer finite difference, {1 / ts:.0f} Hz)", fontsize=10)
    ax = axs[1, 0]
    kpre = max(k0 - 10, 1)
    kk_all = np.arange(kpre, k1 + 1)
    ax.plot(t[kk_all] - ts / 2, (tr.y[kk_all, 0] - tr.y[kk_all - 1, 0]) / ts, "o", ms=3.5, color="tab:blue",
            label="measured (odometer finite difference)")
    sf = np.linspace(0.0, t[k1] - t[k0], 300)
    ax.plot(t[k0] + sf, w0 + K * du * (1 - np.exp(-sf / tau)), color="tab:red",
            label=f"first-order fit: K = {K:.3f} rad/s/V, τ = {1e3 * tau:.1f} ms")
    ax.plot([t[kpre] - ts, t[k0]], [w0, w0], color="tab:red", ls=":")
    ax.axvline(t[k0], color="grey", lw=0.8, ls="--")
    _style(ax, "time [s]", "speed [rad/s]", loc="lower right")
    ax.set_title(f"(c) Fig. 6: step {fit['u_from_v']:.0f} → {fit['u_to_v']:.0f} V, left wheel "
                 f"(residual {fit_rms:.3f} rad/s RMS)", fontsize=10)
    ax = axs[1, 1]
    for side, mk, dx in (("left", "o", -0.12), ("right", "s", 0.12)):
        rows = [s for s in res.per_step if s["wheel"] == side]
        ax.plot([s["u_to_v"] + dx for s in rows], [s["K"] for s in rows], mk, color="tab:blue", label=f"K, {side}")
    ax.axhline(res.K, color="tab:blue", lw=1, label=f"mean K = {res.K:.3f}")
    ax.axhline(K_PAPER, color="tab:blue", lw=1, ls="--", label=f"paper K = {K_PAPER}")
    ax.set_ylim(min(K_PAPER, min(s["K"] for s in res.per_step)) * 0.97,
                max(K_PAPER, max(s["K"] for s in res.per_step)) * 1.03)
    _style(ax, "step to [V]", "K [rad/s/V]", loc="upper left")
    ax2 = ax.twinx()
    for side, mk, dx in (("left", "o", -0.12), ("right", "s", 0.12)):
        rows = [s for s in res.per_step if s["wheel"] == side]
        ax2.plot([s["u_to_v"] + dx for s in rows], [1e3 * s["tau"] for s in rows], mk, mfc="none",
                 color="tab:red", label=f"τ, {side}")
    ax2.axhline(1e3 * res.tau, color="tab:red", lw=1, label=f"mean τ = {1e3 * res.tau:.1f} ms")
    ax2.axhline(1e3 * TAU_PAPER, color="tab:red", lw=1, ls="--", label=f"paper τ = {1e3 * TAU_PAPER:.0f} ms")
    taus = [1e3 * s["tau"] for s in res.per_step]
    ax2.set_ylim(min(min(taus), 1e3 * TAU_PAPER) * 0.9, max(max(taus), 1e3 * TAU_PAPER) * 1.1)
    ax2.set_ylabel("τ [ms]")
    ax2.legend(loc="lower right", fontsize=8)
    last = max(res.per_step, key=lambda s: s["u_to_v"])
    ax.set_title(f"(d) per-step fits (the step to {last['u_to_v']:.0f} V is {last['du_effective_v']:.2f} V "
                 f"effective: {tr.voltage.max():.0f} V limit)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    _save(fig, figdir, fname, title)

    Ks = np.array([s["K"] for s in res.per_step])
    taus_s = np.array([s["tau"] for s in res.per_step])
    numbers = {
        "K_rad_s_per_v": res.K, "tau_s": res.tau, "K_paper": K_PAPER, "tau_paper_s": TAU_PAPER,
        "K_error_pct": 100 * (res.K / K_PAPER - 1), "tau_error_pct": 100 * (res.tau / TAU_PAPER - 1),
        "K_std": float(np.std(Ks)), "tau_std_s": float(np.std(taus_s)),
        "n_steps": len(res.per_step), "sample_period_s": SAMPLE_PERIOD, "slip_pct": res.slip_pct,
        "per_step": [{k: s[k] for k in ("wheel", "u_from_v", "u_to_v", "du_effective_v", "K", "tau")}
                     for s in res.per_step],
        "fit_10_11": {"wheel": "left", "K": K, "tau_s": tau, "w0_rad_s": w0, "du_effective_v": du,
                      "speed_residual_rms_rad_s": fit_rms, "speed_rise_rad_s": rise_w,
                      "residual_pct_of_rise": 100 * fit_rms / rise_w},
        "max_speed_rad_s": float(np.max(speed)),
    }
    comment = (f"Identified on the MuJoCo robot: K = {res.K:.3f} rad/s/V ({numbers['K_error_pct']:+.1f} % from the "
               f"paper's {K_PAPER}) and tau = {1e3 * res.tau:.1f} ms ({numbers['tau_error_pct']:+.1f} % from "
               f"{1e3 * TAU_PAPER:.0f} ms; the joint armature was derived from the paper's tau, so this one agrees "
               f"by construction), averaged over {len(res.per_step)} steps; the first-order fit of the 10 -> 11 V "
               f"step leaves {fit_rms:.3f} rad/s RMS ({numbers['fit_10_11']['residual_pct_of_rise']:.1f} % of the "
               f"{rise_w:.2f} rad/s speed rise, one odometer count per sample is "
               f"{_rad_per_count(tr) / ts:.3f} rad/s), "
               + ("so the first-order model of Eq. (4) describes the step as well as in the paper's Fig. 6."
                  if numbers["fit_10_11"]["residual_pct_of_rise"] < 5 else
                  "more than a first-order model should leave, unlike the paper's Fig. 6."))
    return _result("fig05_06", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- Fig. 8
def fig08(figdir: Path) -> dict:
    """Fig. 8: the PID loop in the Black-Nichols chart, discrete (what runs) and analogue (the design)."""
    fname = "fig08_pid_nichols.png"
    title = "Fig. 8 — PID: loop shaping in the Black-Nichols chart"
    model = discretise()
    Ld = controllers.pid_loop(model)
    Cs = controllers.pid_tf(ts=None)
    Lc = Cs * black_box_tf()
    Lt = ct.sample_system(Cs, model.ts, method="tustin") * model.tf
    pmd = controllers.pid_phase_margin(model)
    pmc = controllers.pid_phase_margin(model, continuous=True)
    _, pmt, _, wct = ct.margin(Lt)
    zoh_loss = math.degrees(pmd["wc_rad_s"] * model.ts / 2)

    fig, ax = plt.subplots(figsize=(8.5, 6.5))
    ct.nichols_grid(ax=ax)
    nyq = math.pi / model.ts
    w = np.logspace(-1, math.log10(0.999 * nyq), 1200)
    for L, lab, col in ((Lc, f"C(s)G(s) analogue design: PM = {pmc['pm_deg']:.1f}°", "tab:blue"),
                        (Ld, f"C(z)G(z), Eq. (6) at Ts = {model.ts:g} s: PM = {pmd['pm_deg']:.1f}°", "tab:red"),
                        (Lt, f"C(z) Tustin, same C(s): PM = {float(pmt):.1f}°", "tab:purple")):
        resp = ct.frequency_response(L, w)
        mag = np.squeeze(resp.magnitude)
        ph = np.degrees(np.unwrap(np.squeeze(resp.phase)))
        ph -= 360.0 * np.round(ph[0] / 360.0 + 0.25)   # branch: phase near -90..-180 deg at low frequency
        ax.plot(ph, 20 * np.log10(mag), color=col, lw=1.6, label=lab)
    for pm, col in ((pmc["pm_deg"], "tab:blue"), (pmd["pm_deg"], "tab:red")):
        ax.plot(-180 + pm, 0.0, "o", color=col, ms=7)
    ax.plot(-180 + PID_PHASE_MARGIN_DEG, 0.0, "x", color="k", ms=10, mew=2,
            label=f"paper's target: PM = {PID_PHASE_MARGIN_DEG:.0f}°")
    ax.plot(-180, 0, "+", color="k", ms=14, mew=1.5)
    ax.set_xlim(-270, -60)
    ax.set_ylim(-40, 60)
    _style(ax, "open-loop phase [deg]", "open-loop gain [dB]", loc="lower right")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    _save(fig, figdir, fname, title)

    numbers = {"pm_discrete_deg": pmd["pm_deg"], "pm_continuous_deg": pmc["pm_deg"],
               "pm_tustin_deg": float(pmt), "wc_discrete_rad_s": pmd["wc_rad_s"],
               "wc_continuous_rad_s": pmc["wc_rad_s"], "wc_tustin_rad_s": float(wct),
               "gm_discrete_db": pmd["gm_db"], "gm_continuous_db": pmc["gm_db"],
               "zoh_half_sample_phase_loss_deg": zoh_loss, "pm_paper_deg": PID_PHASE_MARGIN_DEG,
               "ts_s": model.ts}
    agree = "matching" if abs(pmc["pm_deg"] - PID_PHASE_MARGIN_DEG) < 1.0 else "not matching"
    comment = (f"The analogue loop C(s)G(s) of Table 3 has a {pmc['pm_deg']:.1f} degree phase margin at "
               f"{pmc['wc_rad_s']:.1f} rad/s ({agree} the paper's {PID_PHASE_MARGIN_DEG:.0f} degrees); "
               f"the discrete law of Eq. (6) that runs has {pmd['pm_deg']:.1f} degrees "
               f"({pmd['pm_deg'] - PID_PHASE_MARGIN_DEG:+.1f}), of which {zoh_loss:.1f} degrees are the ZOH "
               f"half-sample delay (a Tustin discretisation gives {float(pmt):.1f}) and the rest the "
               f"backward-difference discretisation.")
    return _result("fig08", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- Figs. 9, 15, 19
def _linear_vs_mujoco(figdir: Path, name: str, fid: str, fname: str, title: str) -> dict:
    tl = _run(name)
    tm = _run(name, plant="mujoco")
    ml, mm = _metrics(tl), _metrics(tm)
    q = _rad_per_count(tm)
    diff = tm.y[:, 0] - tl.y[:, 0]
    rms = _rms(diff)
    rms_true = _rms(tm.theta[:, 0] - tl.y[:, 0])
    slip = float(np.max(np.abs(tm.theta[:, 0] - tm.y[:, 0])))
    slip_end = float(tm.theta[-1, 0] - tm.y[-1, 0])
    last = tm.t >= tm.t[-1] - 1.0                 # the last second, at rest
    rest_v_rms = _rms(tm.voltage[last, 0])
    rest_span = int(np.ptp(tm.counts[last, 0]))
    moves = np.diff(tm.counts[last, 0])
    moves = moves[moves != 0]
    rest_rev = int(np.sum(np.diff(np.sign(moves)) != 0))
    paper = TABLE4[name]

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 4.8))
    a1.plot(tl.t, tl.ref[:, 0], "k--", lw=1, label="set point")
    a1.plot(tl.t, tl.y[:, 0], color="tab:blue", lw=1.8, label=f"linear model (rise {ml['rise_time_s']:.2f} s)")
    a1.plot(tm.t, tm.y[:, 0], color="tab:red", lw=1.2, label=f"MuJoCo, odometer (rise {mm['rise_time_s']:.2f} s)")
    a1.plot(tm.t, tm.theta[:, 0], color="tab:orange", lw=1, ls=":", label="MuJoCo, true wheel angle")
    _style(a1, "time [s]", "wheel angle [rad]", loc="lower right")
    a1.set_title(f"(a) output, 1 rad step (RMS difference {rms:.4f} rad)", fontsize=10)
    a2.plot(tl.t, tl.u[:, 0], color="tab:blue", lw=1.8, label="linear model: controller output")
    a2.plot(tm.t, tm.u[:, 0], color="tab:red", lw=1.2, label="MuJoCo: controller output")
    a2.plot(tm.t, tm.voltage[:, 0], color="tab:gray", lw=0.9, ls="--",
            label="MuJoCo: terminal voltage (+ friction feedforward)")
    _style(a2, "time [s]", "voltage [V]", loc="upper right")
    a2.set_title("(b) input", fontsize=10)
    for a in (a1, a2):
        a.set_xlim(0.5, tl.t[-1])
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    _save(fig, figdir, fname, title)

    numbers = {"rms_diff_rad": rms, "rms_diff_true_wheel_rad": rms_true,
               "max_abs_diff_rad": float(np.max(np.abs(diff))), "peak_slip_rad": slip,
               "final_slip_rad": slip_end, "rest_terminal_voltage_rms_v": rest_v_rms,
               "rest_counts_span": rest_span, "rest_count_reversals": rest_rev,
               "rest_controller_output_max_v": float(np.max(np.abs(tm.u[last, 0]))),
               "rise_time_linear_s": ml["rise_time_s"], "rise_time_mujoco_s": mm["rise_time_s"],
               "settling_time_linear_s": ml["settling_time_s"], "settling_time_mujoco_s": mm["settling_time_s"],
               "overshoot_linear_pct": ml["overshoot_pct"], "overshoot_mujoco_pct": mm["overshoot_pct"],
               "max_input_linear_v": ml["max_abs_input_v"], "max_input_mujoco_v": mm["max_abs_input_v"],
               "max_terminal_voltage_mujoco_v": float(np.max(np.abs(tm.voltage[:, 0]))),
               "final_error_mujoco_rad": mm["final_error_rad"],
               "final_error_mujoco_counts": mm["final_error_rad"] / q,
               "electrical_energy_mujoco_j": float(tm.energy[-1, 0]),
               "rise_time_paper_s": paper["rise_time_s"], "overshoot_paper_pct": paper["overshoot_pct"]}
    close = rms < RMS_IDENTICAL_RAD
    comment = (f"{CONTROLLER_LABELS[name]}: the MuJoCo odometer output differs from the linear model's by "
               f"{rms:.4f} rad RMS ({100 * rms / STEP['amplitude']:.1f} % of the step); rise times "
               f"{ml['rise_time_s']:.2f} s (linear) and {mm['rise_time_s']:.2f} s (MuJoCo) against the paper's "
               f"{paper['rise_time_s']:.2f} s, overshoot {mm['overshoot_pct']:.1f} % on MuJoCo: "
               + ("the responses are nearly identical, as the paper reports" if close else
                  f"not as close as the paper's nearly identical responses (RMS above {RMS_IDENTICAL_RAD} rad)")
               + f"; the true wheel angle ends {slip_end:+.4f} rad from the odometer's (peak slip {slip:.4f} rad"
               + (", from the 12 V transient)" if numbers["max_terminal_voltage_mujoco_v"] >= 11.99 else ")")
               + f"; in the last second the odometer visits {rest_span + 1} counts with {rest_rev} reversals "
               f"and the terminal voltage is {rest_v_rms:.2f} V RMS (friction feedforward included)"
               + (", a quantisation limit cycle: the set point lies between two counts." if rest_rev >= 10 else "."))
    return _result(fid, figdir, fname, title, numbers, comment)



def fig09(figdir: Path) -> dict:
    """Fig. 9: PID with anti-windup, 1 rad step, linear model beside the MuJoCo robot."""
    return _linear_vs_mujoco(figdir, "pid", "fig09", "fig09_pid_steps.png",
                             "Fig. 9 — PID with anti-windup: 1 rad step, linear model and MuJoCo robot")


def fig15(figdir: Path) -> dict:
    """Fig. 15: unconstrained GPC, 1 rad step, linear model beside the MuJoCo robot."""
    return _linear_vs_mujoco(figdir, "gpc", "fig15", "fig15_gpc_steps.png",
                             "Fig. 15 — GPC: 1 rad step, linear model and MuJoCo robot")


def fig19(figdir: Path) -> dict:
    """Fig. 19: LQ-MPC (saturation only), 1 rad step, linear model beside the MuJoCo robot."""
    return _linear_vs_mujoco(figdir, "lqmpc", "fig19", "fig19_lqmpc_steps.png",
                             "Fig. 19 — LQ-MPC: 1 rad step, linear model and MuJoCo robot")


# ----------------------------------------------------------------------------- Fig. 10
class _PredictionRecorder:
    """Wraps a GPC and records its open-loop prediction (Eq. 12) at chosen samples, before each step."""

    def __init__(self, inner, samples):
        self.inner = inner
        self.samples = set(int(k) for k in samples)
        self.preview = inner.preview
        self.ts = inner.ts
        self.pred: dict[int, dict] = {}
        self.k = 0

    @property
    def fallbacks(self) -> int:
        return self.inner.fallbacks

    def reset(self, y0: float = 0.0, u0: float = 0.0) -> None:
        self.inner.reset(y0, u0)
        self.pred = {}
        self.k = 0

    def step(self, y, r_preview) -> float:
        if self.k in self.samples:
            self.pred[self.k] = self.inner.open_loop_prediction(y, r_preview)
        self.k += 1
        return self.inner.step(y, r_preview)


def _gpc_with_predictions(params: dict | None, samples):
    rec = _PredictionRecorder(controllers.build("gpc", params), samples)
    tr = simulate(rundef("gpc", params), controllers=[rec, controllers.build("gpc", params)])
    return tr, rec.pred


def _prediction_gap(tr: Trace, pred: dict, k: int) -> float:
    """RMS of (open-loop prediction y_{k+i|k} - closed-loop y_{k+i}), i = 1..n_y [rad]."""
    p = pred[k]["y"]
    yc = tr.y[k + 1:k + 1 + len(p), 0]
    return _rms(p[:len(yc)] - yc)


def fig10(figdir: Path) -> dict:
    """Fig. 10: GPC open-loop prediction (n_y = 28) around the step against the closed-loop behaviour."""
    fname = "fig10_gpc_prediction.png"
    title = "Fig. 10 — GPC: open-loop prediction against closed-loop behaviour, n_y = 28"
    ny, na = GPC_PAPER["ny"], GPC_PAPER["na"]
    k0 = int(round(STEP["t0"] / TS))
    inst = [k0 - na, k0 - na // 2, k0]                       # step first seen, half way, step instant
    window = list(range(k0 - na, k0 + ny + 1))
    tr, pred = _gpc_with_predictions(None, window)
    gaps = {k: _prediction_gap(tr, pred, k) for k in window}
    # The same gap for other prediction horizons (stable ones: n_y >= 11, see Fig. 11).
    ny_list = [12, 20, ny, 50]
    gap_vs_ny = {}
    for n in ny_list:
        w = list(range(k0 - na, k0 + n + 1))
        trn, pn = _gpc_with_predictions({"ny": n}, w)
        g = [_prediction_gap(trn, pn, k) for k in w]
        gap_vs_ny[n] = {"at_step_rad": _prediction_gap(trn, pn, k0), "mean_rad": float(np.mean(g)),
                        "max_rad": float(np.max(g))}

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5))
    t = tr.t
    a1.plot(t, tr.ref[:, 0], "k--", lw=1, label="set point")
    a1.plot(t, tr.y[:, 0], color="tab:green", lw=2.2, label="closed-loop output")
    a2.step(t, tr.u[:, 0], where="post", color="tab:green", lw=2.2, label="closed-loop input")
    cols = ["tab:blue", "tab:purple", "tab:red"]
    for k, c in zip(inst, cols):
        p = pred[k]
        tp = t[k] + TS * p["i"]
        lab = f"prediction at t = {t[k]:.2f} s (k0{k - k0:+d}): RMS gap {gaps[k]:.3f} rad"
        a1.plot(tp, p["y"], color=c, lw=1.4, marker=".", ms=3, label=lab)
        a1.axvspan(t[k], tp[-1], color=c, alpha=0.06)
        a2.step(np.concatenate([[t[k]], tp[:-1]]), p["u"], where="post", color=c, lw=1.2,
                label=f"predicted inputs at t = {t[k]:.2f} s (held after n_u = {GPC_PAPER['nu']})")
    a1.set_xlim(t[k0 - na] - 0.1, t[k0] + 2.2 * ny * TS)
    a1.set_ylim(-0.05, 1.45)
    a2.set_xlim(*a1.get_xlim())
    _style(a1, "time [s]", "wheel angle [rad]", loc="upper left")
    _style(a2, "time [s]", "voltage [V]", loc="upper right")
    a1.set_title(f"(a) output, linear model, n_y = {ny}, n_u = {GPC_PAPER['nu']}, n_a = {na}", fontsize=10)
    a2.set_title("(b) input", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    _save(fig, figdir, fname, title)

    g_all = np.array([gaps[k] for k in window])
    p_end = float(pred[k0]["y"][-1])
    y_end = float(tr.y[k0 + ny, 0])
    numbers = {"ny": ny, "na": na, "nu": GPC_PAPER["nu"], "step_sample": k0,
               "rms_gap_at_step_rad": gaps[k0], "rms_gap_first_seen_rad": gaps[k0 - na],
               "rms_gap_half_way_rad": gaps[k0 - na // 2],
               "rms_gap_mean_rad": float(g_all.mean()), "rms_gap_max_rad": float(g_all.max()),
               "rms_gap_max_at_s": float(t[window[int(g_all.argmax())]]),
               "prediction_instants_s": [float(t[k]) for k in inst],
               "gap_vs_ny": {str(n): v for n, v in gap_vs_ny.items()},
               "ny_smallest_mean_gap": min(ny_list, key=lambda n: gap_vs_ny[n]["mean_rad"]),
               "predicted_at_horizon_end_rad": p_end, "closed_loop_at_horizon_end_rad": y_end}
    best = numbers["ny_smallest_mean_gap"]
    comment = (f"At the step instant the n_y = {ny} open-loop prediction departs from the closed loop by "
               f"{gaps[k0]:.3f} rad RMS over its horizon ({gaps[k0 - na]:.3f} rad when the step first enters the "
               f"preview, {na} samples earlier): with n_u = 1 the prediction holds the input constant, so the "
               f"integrating plant's predicted angle "
               + (f"overshoots ({p_end:.2f} rad at the horizon end) where the closed loop brakes ({y_end:.2f} rad). "
                  if p_end > y_end else f"ends at {p_end:.2f} rad against the closed loop's {y_end:.2f} rad. ")
               + f"Over the transient the "
               f"mean gap is {gap_vs_ny[ny]['mean_rad']:.3f} rad for n_y = {ny} against "
               + ", ".join(f"{gap_vs_ny[n]['mean_rad']:.3f} (n_y = {n})" for n in ny_list if n != ny)
               + (f": n_y = {ny} gives the closest match among these, as the paper chose it."
                  if best == ny else
                  (": the gap grows with the horizon" if _monotone([gap_vs_ny[n]["mean_rad"] for n in ny_list])
                   else f": the gap is smallest for n_y = {best}")
                  + f" (a shorter horizon has less room to depart), so this measure does not single out n_y = {ny}; "
                  "the paper's choice rests on a visual reading of its Fig. 10."))
    return _result("fig10", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- Fig. 11
def _gpc_spectral_radius(g) -> float:
    r"""Largest closed-loop pole modulus of the unsaturated GPC law on its own design model.

    The law (Eq. 20) is :math:`(1 + D_k(z^{-1}) z^{-1}) \Delta u_k = -N_k(z^{-1}) y_k + P_r r`
    and the CARIMA model (Eq. 10) :math:`A(z^{-1}) y_k = b(z^{-1}) \Delta u_k`, so the
    characteristic polynomial is :math:`A (1 + D_k z^{-1}) + b N_k` in :math:`z^{-1}`.
    """
    D = np.concatenate([[1.0], np.atleast_1d(g.Dk)])
    b = np.concatenate([[0.0], g.b])
    p1 = np.convolve(g.A, D)
    p2 = np.convolve(b, np.atleast_1d(g.Nk))
    ch = np.zeros(max(len(p1), len(p2)))
    ch[:len(p1)] += p1
    ch[:len(p2)] += p2
    return float(np.max(np.abs(np.roots(ch))))


def fig11(figdir: Path) -> dict:
    """Fig. 11: choice of the prediction horizon n_y, with an unstable short horizon."""
    fname = "fig11_gpc_ny.png"
    title = "Fig. 11 — GPC: selection of the prediction horizon n_y"
    ny_paper = GPC_PAPER["ny"]
    scan = list(range(1, 51))
    rho = {n: _gpc_spectral_radius(controllers.build("gpc", {"ny": n})) for n in scan}
    unstable = [n for n in scan if rho[n] > 1.0 + 1e-9]
    short_unstable = [n for n in unstable if n < ny_paper]
    ny_bad = max(short_unstable, key=lambda n: rho[n]) if short_unstable else None
    shown = sorted({*(n for n in (ny_bad,) if n is not None), 10, 15, ny_paper, 50})
    runs = {n: _run("gpc", {"ny": n}) for n in shown}
    per_ny = {}
    for n, tr in runs.items():
        m = _metrics(tr)
        per_ny[str(n)] = {"rise_time_s": m["rise_time_s"], "overshoot_pct": m["overshoot_pct"],
                          "settling_time_s": m["settling_time_s"], "max_abs_input_v": m["max_abs_input_v"],
                          "final_error_rad": m["final_error_rad"],
                          "max_abs_output_rad": float(np.max(np.abs(tr.y[:, 0]))),
                          "spectral_radius": rho[n], "unstable": n in unstable}
    # Divergence of the unstable horizon over a long run: with the 12 V bound and without it.
    long = {}
    if ny_bad is not None:
        for lab, p in (("bounded_12v", {"ny": ny_bad}), ("unbounded", {"ny": ny_bad, "umax": 1e6})):
            tr = _run("gpc", p, duration=20.0)
            e = tr.y[:, 0] - tr.ref[:, 0]
            over = np.flatnonzero(np.abs(tr.y[:, 0]) > 10 * STEP["amplitude"])
            early = np.abs(e[(tr.t >= 2) & (tr.t < 6)]).max()
            late = np.abs(e[tr.t >= 16]).max()
            long[lab] = {"trace": tr, "max_abs_output_rad": float(np.max(np.abs(tr.y[:, 0]))),
                         "t_exceeds_10x_s": float(tr.t[over[0]]) if over.size else None,
                         "error_envelope_growth": float(late / early),
                         "max_abs_input_v": float(np.abs(tr.u[:, 0]).max())}

    fig, axs = plt.subplots(1, 3, figsize=(16, 5), gridspec_kw={"width_ratios": [1.3, 1, 1]})
    a1, a2, a3 = axs
    ylim = (-1.0, 3.0)
    a1.plot(runs[shown[0]].t, runs[shown[0]].ref[:, 0], "k--", lw=1, label="set point")
    for n in shown:
        tr = runs[n]
        st = per_ny[str(n)]
        bad = st["unstable"]
        lab = (f"n_y = {n}" + (" (UNSTABLE)" if bad else f": rise {st['rise_time_s']:.2f} s, "
                               f"overshoot {st['overshoot_pct']:.1f} %"))
        a1.plot(tr.t, tr.y[:, 0], lw=2.2 if n == ny_paper else 1.3, ls="--" if bad else "-", label=lab)
    a1.set_ylim(*ylim)
    a1.text(0.02, 0.03, f"axis clipped to [{ylim[0]:g}, {ylim[1]:g}] rad", transform=a1.transAxes, fontsize=8)
    _style(a1, "time [s]", "wheel angle [rad]", loc="upper left")
    a1.set_title("(a) 1 rad step, linear model (12 V bound)", fontsize=10)
    a2.plot(scan, [rho[n] for n in scan], "o-", ms=3, color="tab:blue")
    a2.axhline(1.0, color="tab:red", lw=1, label="stability limit |z| = 1")
    a2.axvline(ny_paper, color="k", ls=":", label=f"paper: n_y = {ny_paper}")
    if unstable:
        a2.axvspan(min(unstable) - 0.5, max(unstable) + 0.5, color="tab:red", alpha=0.1,
                   label=f"unstable: n_y = {min(unstable)}..{max(unstable)}")
    _style(a2, "prediction horizon n_y [samples]", "largest closed-loop |pole|")
    a2.set_title("(b) closed-loop pole radius (unsaturated law)", fontsize=10)
    if ny_bad is not None:
        for lab, c, txt in (("unbounded", "tab:red", "law unbounded"), ("bounded_12v", "tab:blue", "12 V bound")):
            tr = long[lab]["trace"]
            a3.plot(tr.t, tr.y[:, 0], color=c, lw=1, label=f"n_y = {ny_bad}, {txt}")
        a3.plot(long["unbounded"]["trace"].t, long["unbounded"]["trace"].ref[:, 0], "k--", lw=1, label="set point")
        a3.axhline(10 * STEP["amplitude"], color="grey", ls=":", lw=1, label="10 × set point")
        a3.axhline(-10 * STEP["amplitude"], color="grey", ls=":", lw=1)
        _style(a3, "time [s]", "wheel angle [rad]", loc="lower left")
        a3.set_title(f"(c) n_y = {ny_bad} over 20 s", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    _save(fig, figdir, fname, title)

    numbers = {"shown_ny": shown, "per_ny": per_ny, "unstable_ny": unstable,
               "first_stable_ny": next((n for n in scan if n not in unstable), None),
               "ny_unstable_shown": ny_bad, "spectral_radius": {str(n): rho[n] for n in scan},
               "ny_smallest_radius": min(scan, key=lambda n: rho[n]),
               "long_run_unstable": {k: {kk: vv for kk, vv in v.items() if kk != "trace"} for k, v in long.items()},
               "ny_paper": ny_paper}
    stable_shown = [n for n in shown if n not in unstable]
    rises = [per_ny[str(n)]["rise_time_s"] for n in stable_shown]
    slower = _monotone(rises, increasing=True)
    comment = (f"With n_u = 1, n_a = 18 and lambda = 1 the closed loop is unstable for n_y = "
               f"{min(unstable)}..{max(unstable)} (largest pole modulus {rho[ny_bad]:.4f} at n_y = {ny_bad}); "
               f"the growth is slow: with the 12 V bound the response "
               + ("stays in a bounded oscillation (limit cycle, at most "
                  f"{long['bounded_12v']['max_abs_output_rad']:.1f} rad over 20 s)"
                  if long["bounded_12v"]["t_exceeds_10x_s"] is None else
                  f"exceeds 10 times the set point after {long['bounded_12v']['t_exceeds_10x_s']:.1f} s")
               + (f", without it the output exceeds 10 times the set point after "
                  f"{long['unbounded']['t_exceeds_10x_s']:.1f} s. " if long["unbounded"]["t_exceeds_10x_s"] is not None
                  else ", and even without it stays below 10 times the set point over 20 s. ")
               if ny_bad is not None else "No short prediction horizon is unstable here, unlike the paper. ")
    comment += (f"Among the stable horizons shown ({', '.join(map(str, stable_shown))}) the rise time goes "
                f"{_fmt_list(rises)} s and the overshoot "
                f"{_fmt_list([per_ny[str(n)]['overshoot_pct'] for n in stable_shown], '.1f')} %: "
                + ("longer horizons are slower and more cautious, as the paper says."
                   if slower else "longer horizons are not uniformly slower here."))
    return _result("fig11", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- Fig. 12
def fig12(figdir: Path) -> dict:
    """Fig. 12: closed-loop cost J (Eq. 19) against the feedforward horizon n_a."""
    fname = "fig12_gpc_na.png"
    title = "Fig. 12 — GPC: selection of the feedforward horizon n_a (cost J against n_a)"
    lam = GPC_PAPER["lam"]
    na_paper, ny = GPC_PAPER["na"], GPC_PAPER["ny"]
    nas = list(range(0, 41))
    Je, Ju, J, traces = [], [], [], {}
    for na in nas:
        tr = _run("gpc", {"na": na})
        e = tr.ref[:, 0] - tr.y[:, 0]
        du = np.diff(tr.u[:, 0], prepend=0.0)
        Je.append(float(np.sum(e * e)))
        Ju.append(float(lam * np.sum(du * du)))
        J.append(Je[-1] + Ju[-1])
        traces[na] = tr
    J_arr = np.array(J)
    jmin = float(J_arr.min())
    argmin = int(nas[int(np.flatnonzero(J_arr <= jmin * (1 + 1e-9))[0])])
    settle = int(nas[int(np.flatnonzero(J_arr <= jmin * 1.01)[0])])
    na_err_min = int(nas[int(np.argmin(Je))])

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5))
    a1.plot(nas, J, "o-", ms=4, color="k", label="J = Σ e² + λ Σ Δu²")
    a1.plot(nas, Je, "s-", ms=3, color="tab:blue", label="tracking part Σ e²")
    a1.plot(nas, Ju, "^-", ms=3, color="tab:orange", label="input part λ Σ Δu²")
    a1.axvline(na_paper, color="tab:red", ls="--", label=f"paper: n_a = {na_paper} (J = {J[nas.index(na_paper)]:.2f})")
    a1.plot(argmin, jmin, "*", color="tab:green", ms=14, label=f"minimum: n_a = {argmin} (J = {jmin:.2f})")
    a1.axvline(ny, color="grey", ls=":", label=f"n_a = n_y = {ny}: longer preview has no effect")
    _style(a1, "feedforward horizon n_a [samples]", "closed-loop cost J [rad², V²]")
    a1.set_title(f"(a) Eq. (19) summed over the 1 rad step run, λ = {lam:g}", fontsize=10)
    a2.plot(traces[0].t, traces[0].ref[:, 0], "k--", lw=1, label="set point")
    for na in sorted({0, na_paper, argmin}):
        a2.plot(traces[na].t, traces[na].y[:, 0], lw=1.8 if na == na_paper else 1.2, label=f"n_a = {na}")
    a2.set_xlim(0.6, 2.0)
    _style(a2, "time [s]", "wheel angle [rad]", loc="lower right")
    a2.set_title("(b) output: anticipation of the step", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    _save(fig, figdir, fname, title)

    numbers = {"na": nas, "J": J, "J_error": Je, "J_input": Ju, "lambda": lam,
               "J_at_0": J[0], "J_at_paper_na": J[nas.index(na_paper)], "na_paper": na_paper,
               "argmin_na": argmin, "J_min": jmin, "na_within_1pct_of_min": settle,
               "argmin_tracking_error_na": na_err_min, "ny": ny,
               "J_reduction_at_paper_na_pct": 100 * (1 - J[nas.index(na_paper)] / J[0])}
    comment = (f"J falls from {J[0]:.2f} without preview to {J[nas.index(na_paper)]:.2f} at n_a = {na_paper} "
               f"({numbers['J_reduction_at_paper_na_pct']:.0f} % less) and settles at its minimum {jmin:.2f} from "
               f"n_a = {argmin} on (= n_y: preview beyond the prediction horizon is unused); the paper's n_a = "
               f"{na_paper} is {'before' if na_paper < argmin else 'not before'} the minimum, as its rule "
               f"\"select n_a before J settles\" asks, and close to where the tracking part alone is least "
               f"(n_a = {na_err_min}, errors balanced on both sides of the step).")
    return _result("fig12", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- Figs. 13, 14, 18
def _sweep(name: str, key: str, values, t0: float = STEP["t0"], **setpoint):
    runs = {v: _run(name, {key: v}, t0=t0, **setpoint) for v in values}
    stats = {}
    for v, tr in runs.items():
        m = _metrics(tr, t0)
        e = tr.ref[:, 0] - tr.y[:, 0]
        stats[v] = {**m, "sum_sq_error_rad2": float(np.sum(e * e))}
    return runs, stats


def _sweep_plot(figdir, fname, title, runs, stats, label, paper_value, sym, extra=None):
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5))
    first = next(iter(runs.values()))
    a1.plot(first.t, first.ref[:, 0], "k--", lw=1, label="set point")
    if extra is not None:
        a1.plot(extra["t"], extra["y"], color="k", lw=2.5, alpha=0.3, label=extra["label"])
    for v, tr in runs.items():
        st = stats[v]
        lw = 2.2 if v == paper_value else 1.2
        a1.plot(tr.t, tr.y[:, 0], lw=lw, label=f"{sym} = {v:g}: rise {st['rise_time_s']:.2f} s, "
                                                f"overshoot {st['overshoot_pct']:.1f} %")
        a2.step(tr.t, tr.u[:, 0], where="post", lw=lw, label=f"{sym} = {v:g}: max {st['max_abs_input_v']:.2f} V")
    for a in (a1, a2):
        a.set_xlim(0.6, first.t[-1])
    _style(a1, "time [s]", "wheel angle [rad]", loc="lower right")
    _style(a2, "time [s]", "voltage [V]", loc="upper right")
    a1.set_title(f"(a) output, linear model ({label})", fontsize=10)
    a2.set_title("(b) input", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    _save(fig, figdir, fname, title)


def fig13(figdir: Path) -> dict:
    """Fig. 13: choice of the control horizon n_u (1, 2, 4, 8)."""
    fname = "fig13_gpc_nu.png"
    title = "Fig. 13 — GPC: selection of the input horizon n_u"
    values = [1, 2, 4, 8]
    runs, stats = _sweep("gpc", "nu", values)
    _sweep_plot(figdir, fname, title, runs, stats, f"n_y = {GPC_PAPER['ny']}, n_a = {GPC_PAPER['na']}, "
                f"λ = {GPC_PAPER['lam']:g}", GPC_PAPER["nu"], "n_u")
    ov = [stats[v]["overshoot_pct"] for v in values]
    rise = [stats[v]["rise_time_s"] for v in values]
    numbers = {"nu": values, "per_nu": {str(v): stats[v] for v in values}, "overshoot_pct": ov,
               "rise_time_s": rise, "nu_paper": GPC_PAPER["nu"]}
    agree = _monotone(ov, True) and _monotone(rise, False) and ov[-1] > ov[0]
    comment = (f"Overshoot {_fmt_list(ov)} % and rise time {_fmt_list(rise)} s for n_u = "
               f"{', '.join(map(str, values))}: "
               + ("a larger n_u gives overshoot for a slightly faster output, as the paper says, and n_u = 1 "
                  f"keeps the overshoot at {ov[0]:.2f} %." if agree else
                  "the trend differs from the paper's (overshoot growing with n_u for a faster output)."))
    return _result("fig13", figdir, fname, title, numbers, comment)


def fig14(figdir: Path) -> dict:
    """Fig. 14: choice of the input weight lambda (0.1, 1, 10, 100)."""
    fname = "fig14_gpc_lambda.png"
    title = "Fig. 14 — GPC: selection of the input weight λ"
    values = [0.1, 1.0, 10.0, 100.0]
    runs, stats = _sweep("gpc", "lam", values)
    _sweep_plot(figdir, fname, title, runs, stats, f"n_y = {GPC_PAPER['ny']}, n_u = {GPC_PAPER['nu']}, "
                f"n_a = {GPC_PAPER['na']}", GPC_PAPER["lam"], "λ")
    umax = [stats[v]["max_abs_input_v"] for v in values]
    rise = [stats[v]["rise_time_s"] for v in values]
    ov = [stats[v]["overshoot_pct"] for v in values]
    sett = [stats[v]["settling_time_s"] for v in values]
    sse = [stats[v]["sum_sq_error_rad2"] for v in values]
    numbers = {"lambda": values, "per_lambda": {f"{v:g}": stats[v] for v in values}, "max_input_v": umax,
               "rise_time_s": rise, "overshoot_pct": ov, "settling_time_s": sett, "sum_sq_error_rad2": sse,
               "lambda_paper": GPC_PAPER["lam"]}
    softer = _monotone(umax, False)
    slower = _monotone(rise, True)
    comment = (f"For lambda = {', '.join(f'{v:g}' for v in values)} the peak input is {_fmt_list(umax)} V "
               + ("(softer as lambda grows, as the paper says)" if softer else "(not uniformly softer)")
               + f", the rise time {_fmt_list(rise)} s and the overshoot {_fmt_list(ov, '.1f')} %: "
               + ("the output is slower for larger lambda, as in the paper" if slower else
                  "a larger lambda does not simply slow the output as the paper says: with n_u = 1 on this "
                  "integrating plant it lowers the loop's damping (overshoot, settling "
                  f"{_fmt_list(sett)} s, '-' = not settled in the run)")
               + (f", and the smallest lambda hastens the rise ({rise[0]:.2f} s against {rise[1]:.2f} s) "
                  "as the paper says." if rise[0] < rise[1] else
                  f", while the smallest lambda does not hasten it ({rise[0]:.2f} s against {rise[1]:.2f} s)."))
    return _result("fig14", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- Fig. 16
def _big_step_stats(tr: Trace, t0: float, amplitude: float) -> dict:
    m = _metrics(tr, t0)
    th = tr.theta[:, 0]
    slip = th - tr.y[:, 0]
    q = _rad_per_count(tr) if tr.meta.get("plant") == "mujoco" else float("nan")
    return {"overshoot_odometer_pct": m["overshoot_pct"],
            "overshoot_true_wheel_pct": overshoot_pct(th, amplitude),
            "peak_slip_rad": float(np.max(np.abs(slip))), "final_slip_rad": float(slip[-1]),
            "final_error_rad": m["final_error_rad"], "final_error_true_wheel_rad": float(amplitude - th[-1]),
            "final_error_counts": m["final_error_rad"] / q if math.isfinite(q) else None,
            "rise_time_s": m["rise_time_s"], "settling_time_s": m["settling_time_s"],
            "max_controller_output_v": m["max_abs_input_v"],
            "max_terminal_voltage_v": float(np.max(np.abs(tr.voltage[:, 0]))),
            "electrical_energy_j": float(tr.energy[-1, 0]) if np.isfinite(tr.energy[-1, 0]) else None}


def fig16(figdir: Path) -> dict:
    """Fig. 16: 30 rad step on the MuJoCo robot, constrained against unconstrained GPC; slip shows."""
    fname = "fig16_gpc_constraints_30rad.png"
    title = "Fig. 16 — GPC: constrained against unconstrained law, 30 rad step (MuJoCo robot)"
    A, t0, T = 30.0, 1.0, 6.0
    # The unconstrained law does not know the 12 V bound (its own output and memory u_{k-1} are not
    # limited, umax = 1e6 V); only the motor driver limits the terminal voltage to 12 V (wmr_sim.loop).
    # With n_u = 1, "constrained": false is the saturated law, identical to the QP (a clip of the increment).
    cases = {"constrained": {"constrained": True},
             "constrained_false_param": {"constrained": False},
             "unconstrained": {"constrained": False, "umax": 1e6}}
    mj = build_plant(rundef("gpc", plant="mujoco"))
    traces = {k: _run("gpc", p, "mujoco", on=mj, amplitude=A, t0=t0, duration=T) for k, p in cases.items()}
    lin_traces = {k: _run("gpc", cases[k], amplitude=A, t0=t0, duration=T) for k in ("constrained", "unconstrained")}
    stats = {k: _big_step_stats(tr, t0, A) for k, tr in traces.items()}
    lin_stats = {k: _big_step_stats(tr, t0, A) for k, tr in lin_traces.items()}
    same = float(np.max(np.abs(traces["constrained"].y[:, 0] - traces["constrained_false_param"].y[:, 0])))

    fig, axs = plt.subplots(1, 3, figsize=(16, 5))
    a1, a2, a3 = axs
    tc, tu = traces["constrained"], traces["unconstrained"]
    a1.plot(tc.t, tc.ref[:, 0], "k--", lw=1, label="set point")
    for tr, c, lab in ((tc, "tab:blue", "constrained"), (tu, "tab:red", "unconstrained")):
        st = stats["constrained" if tr is tc else "unconstrained"]
        a1.plot(tr.t, tr.y[:, 0], color=c, lw=1.8,
                label=f"{lab}: odometer (overshoot {st['overshoot_odometer_pct']:.1f} %)")
        a1.plot(tr.t, tr.theta[:, 0], color=c, lw=1, ls=":",
                label=f"{lab}: true wheel (overshoot {st['overshoot_true_wheel_pct']:.1f} %)")
    _style(a1, "time [s]", "wheel angle [rad]", loc="upper left")
    a1.set_title("(a) output: odometer and true wheel angle", fontsize=10)
    for tr, c, lab in ((tc, "tab:blue", "constrained"), (tu, "tab:red", "unconstrained")):
        a2.plot(tr.t, tr.theta[:, 0] - tr.y[:, 0], color=c, lw=1.3, label=f"{lab}: peak "
                f"{stats['constrained' if tr is tc else 'unconstrained']['peak_slip_rad']:.2f} rad")
    _style(a2, "time [s]", "slip: true wheel − odometer [rad]", loc="lower left")
    a2.set_title("(b) wheel slip (the odometers do not slip)", fontsize=10)
    for tr, c, lab in ((tc, "tab:blue", "constrained"), (tu, "tab:red", "unconstrained")):
        a3.step(tr.t, tr.voltage[:, 0], where="post", color=c, lw=1.2, label=f"{lab}: terminal voltage")
    a3.set_ylim(-13.5, 13.5)
    a3.text(0.02, 0.03, f"unconstrained law output reaches {stats['unconstrained']['max_controller_output_v']:.0f} V "
            "(not shown): the motor driver clips it", transform=a3.transAxes, fontsize=8)
    _style(a3, "time [s]", "voltage [V]", loc="upper right")
    a3.set_title("(c) input at the motor terminals", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    _save(fig, figdir, fname, title)

    numbers = {"amplitude_rad": A, "duration_s": T, "mujoco": stats, "linear": lin_stats,
               "constrained_false_equals_constrained_max_diff_rad": same,
               "unconstrained_umax_v": cases["unconstrained"]["umax"]}
    c, u = stats["constrained"], stats["unconstrained"]
    better = c["overshoot_odometer_pct"] <= u["overshoot_odometer_pct"]
    comment = (f"Constrained GPC: odometer overshoot {c['overshoot_odometer_pct']:.2f} %, final error "
               f"{c['final_error_rad']:+.4f} rad; the law unaware of the 12 V bound winds up: overshoot "
               f"{u['overshoot_odometer_pct']:.0f} % ({lin_stats['unconstrained']['overshoot_odometer_pct']:.0f} % on "
               f"the linear model) and {u['final_error_rad']:+.2f} rad still to go after {T - t0:.0f} s, so "
               + ("taking the constraints into account considerably improves the response, as in the paper. " if better
                  else "the constraints do not improve the response here, unlike the paper. ")
               + f"The wheels slip under full voltage (peak {c['peak_slip_rad']:.2f} rad constrained, "
               f"{u['peak_slip_rad']:.2f} rad unconstrained) while the odometers do not: the constrained run's "
               f"true wheel angle overshoots by {c['overshoot_true_wheel_pct']:.2f} % where the odometer shows "
               f"{c['overshoot_odometer_pct']:.2f} %, the sliding the paper gives as the cause of its overshoot. "
               f"(With n_u = 1, \"constrained\": false gives the same run: max difference {same:.1e} rad.)")
    return _result("fig16", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- Figs. 17, 20
def _ramp_stats(tr: Trace, t_start: float, t_end: float, amplitude: float) -> dict:
    e = tr.ref[:, 0] - tr.y[:, 0]
    t = tr.t
    mid = (t >= t_start + 0.25 * (t_end - t_start)) & (t <= t_start + 0.75 * (t_end - t_start))
    after = t >= t_end
    over = float(max(0.0, np.max(tr.y[after, 0] - amplitude)))
    mujoco = tr.meta.get("plant") == "mujoco"
    q = _rad_per_count(tr) if mujoco else float("nan")
    return {"tracking_rms_rad": _rms(e), "tracking_max_rad": float(np.max(np.abs(e))),
            "mid_ramp_error_rad": float(np.mean(e[mid])), "final_error_rad": float(e[-1]),
            "overshoot_rad": over, "overshoot_pct": 100 * over / amplitude,
            "final_error_counts": float(e[-1] / q) if mujoco else None,
            "overshoot_counts": over / q if mujoco else None,
            "max_abs_input_v": float(np.max(np.abs(tr.u[:, 0]))),
            "peak_slip_rad": float(np.max(np.abs(tr.theta[:, 0] - tr.y[:, 0]))) if mujoco else None}


def _ramp_figure(figdir: Path, name: str, fid: str, fname: str, title: str) -> dict:
    R = RAMP
    t_end = R["t0"] + R["amplitude"] / R["slope"]
    sp = {"kind": "ramp", "slope": R["slope"], "t0": R["t0"], "duration": R["duration"], "amplitude": R["amplitude"]}
    tl = _run(name, **sp)
    tm = _run(name, plant="mujoco", **sp)
    sl = _ramp_stats(tl, R["t0"], t_end, R["amplitude"])
    sm = _ramp_stats(tm, R["t0"], t_end, R["amplitude"])

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(13, 5))
    a1.plot(tl.t, tl.ref[:, 0], "k--", lw=1, label=f"ramp set point ({R['slope']:g} rad/s to {R['amplitude']:g} rad)")
    a1.plot(tl.t, tl.y[:, 0], color="tab:blue", lw=1.8, label="linear model")
    a1.plot(tm.t, tm.y[:, 0], color="tab:red", lw=1.2, label="MuJoCo, odometer")
    a1.plot(tm.t, tm.theta[:, 0], color="tab:orange", lw=1, ls=":", label="MuJoCo, true wheel angle")
    _style(a1, "time [s]", "wheel angle [rad]", loc="upper left")
    a1.set_title(f"(a) output, {CONTROLLER_LABELS[name]} with the paper's tuning", fontsize=10)
    ins = a1.inset_axes([0.52, 0.08, 0.45, 0.42])
    for tr, c, ls, lw in ((tl, "k", "--", 1), (tl, "tab:blue", "-", 1.8), (tm, "tab:red", "-", 1.2)):
        ins.plot(tr.t, tr.ref[:, 0] if c == "k" else tr.y[:, 0], color=c, ls=ls, lw=lw)
    ins.plot(tm.t, tm.theta[:, 0], color="tab:orange", lw=1, ls=":")
    ins.set_xlim(t_end - 0.3, t_end + 1.0)
    ins.set_ylim(R["amplitude"] - 0.25, R["amplitude"] + 0.05)
    ins.grid(True, alpha=0.35)
    ins.tick_params(labelsize=7)
    ins.set_title("end of the ramp (enlarged)", fontsize=8)
    a1.indicate_inset_zoom(ins, edgecolor="grey")
    a2.plot(tl.t, tl.ref[:, 0] - tl.y[:, 0], color="tab:blue", lw=1.8,
            label=f"linear: RMS {sl['tracking_rms_rad']:.3f} rad, max {sl['tracking_max_rad']:.3f} rad")
    a2.plot(tm.t, tm.ref[:, 0] - tm.y[:, 0], color="tab:red", lw=1.2,
            label=f"MuJoCo: RMS {sm['tracking_rms_rad']:.3f} rad, max {sm['tracking_max_rad']:.3f} rad")
    a2.axhline(0, color="k", lw=0.8)
    _style(a2, "time [s]", "tracking error r − y [rad]", loc="upper right")
    a2.set_title("(b) tracking error", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    _save(fig, figdir, fname, title)

    numbers = {"ramp": {**R, "t_end_s": t_end}, "linear": sl, "mujoco": sm,
               "rms_diff_linear_mujoco_rad": _rms(tm.y[:, 0] - tl.y[:, 0])}
    smooth = (sm["overshoot_counts"] <= OVERSHOOT_COUNTS_SMOOTH) and (sl["overshoot_pct"] <= 0.1)
    comment = (f"{CONTROLLER_LABELS[name]} follows the {R['slope']:g} rad/s ramp with {sl['tracking_rms_rad']:.3f} rad "
               f"RMS error on the linear model and {sm['tracking_rms_rad']:.3f} rad on MuJoCo (largest "
               f"{sm['tracking_max_rad']:.3f} rad at the corners of the ramp, {sm['mid_ramp_error_rad']:+.4f} rad in "
               f"its middle); at the end it reaches {R['amplitude']:g} rad with {sm['overshoot_counts']:.1f} odometer "
               f"counts of overshoot on MuJoCo ({sl['overshoot_pct']:.3f} % on the linear model) and a final error of "
               f"{sm['final_error_counts']:+.1f} counts, "
               + (f"smoothly and without visible overshoot (within {OVERSHOOT_COUNTS_SMOOTH:g} counts, "
                  f"{OVERSHOOT_COUNTS_SMOOTH * _rad_per_count(tm) * 1e3:.1f} mrad), "
                  "as the paper shows." if smooth and sm["overshoot_counts"] > 0 else
                  "smoothly and without overshoot, as the paper shows." if smooth else
                  "with more overshoot than the paper's smooth approach."))
    return _result(fid, figdir, fname, title, numbers, comment)


def fig17(figdir: Path) -> dict:
    """Fig. 17: GPC on a ramp set point, linear model and MuJoCo robot."""
    return _ramp_figure(figdir, "gpc", "fig17", "fig17_gpc_ramp.png", "Fig. 17 — GPC: ramp set point")


def fig20(figdir: Path) -> dict:
    """Fig. 20: LQ-MPC on a ramp set point, linear model and MuJoCo robot."""
    return _ramp_figure(figdir, "lqmpc", "fig20", "fig20_lqmpc_ramp.png", "Fig. 20 — LQ-MPC: ramp set point")


# ----------------------------------------------------------------------------- Fig. 18
def fig18(figdir: Path) -> dict:
    """Fig. 18: the LQ-MPC input weight R (0.005, 0.045, 0.5, 5), beside the GPC step it was matched to."""
    fname = "fig18_lqmpc_r.png"
    title = "Fig. 18 — LQ-MPC: impact of the input weight R"
    values = [0.005, 0.045, 0.5, 5.0]
    r_paper = LQMPC_PAPER["r"]
    gpc = _run("gpc")
    mg = _metrics(gpc)
    runs, stats = _sweep("lqmpc", "r", values)
    for v, tr in runs.items():
        stats[v]["rms_vs_gpc_rad"] = _rms(tr.y[:, 0] - gpc.y[:, 0])
    grid = np.geomspace(values[0], values[-1], 31)
    grid_rms = [_rms(_run("lqmpc", {"r": float(R)}).y[:, 0] - gpc.y[:, 0]) for R in grid]
    r_best = float(grid[int(np.argmin(grid_rms))])
    _sweep_plot(figdir, fname, title, runs, stats, f"n_c = {LQMPC_PAPER['nc']}, n_a = {LQMPC_PAPER['na']}, "
                "Q = CᵀC", r_paper, "R",
                extra={"t": gpc.t, "y": gpc.y[:, 0], "label": f"GPC, paper tuning (rise {mg['rise_time_s']:.2f} s)"})
    numbers = {"R": values, "per_R": {f"{v:g}": stats[v] for v in values}, "R_paper": r_paper,
               "gpc_rise_time_s": mg["rise_time_s"], "gpc_overshoot_pct": mg["overshoot_pct"],
               "R_grid": grid.tolist(), "R_grid_rms_vs_gpc_rad": grid_rms, "R_best_match_gpc": r_best,
               "rise_time_s": [stats[v]["rise_time_s"] for v in values],
               "overshoot_pct": [stats[v]["overshoot_pct"] for v in values],
               "max_input_v": [stats[v]["max_abs_input_v"] for v in values]}
    sp = stats[r_paper]
    near = abs(math.log(r_best / r_paper)) < math.log(1.6)
    comment = (f"R = {r_paper:g} gives a rise time of {sp['rise_time_s']:.2f} s and {sp['overshoot_pct']:.2f} % "
               f"overshoot against the GPC's {mg['rise_time_s']:.2f} s and {mg['overshoot_pct']:.2f} % "
               f"({sp['rms_vs_gpc_rad']:.3f} rad RMS apart), with a peak input of {sp['max_abs_input_v']:.2f} V; "
               f"the best match to the GPC output on a {len(grid)}-point grid is R = {r_best:.3g}, "
               + ("close to the paper's choice" if near else "away from the paper's choice")
               + f"; smaller R is faster with overshoot ({stats[values[0]]['overshoot_pct']:.1f} % at R = "
               f"{values[0]:g}), larger R slower (rise {stats[values[-1]]['rise_time_s']:.2f} s at "
               f"R = {values[-1]:g}).")
    return _result("fig18", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- Fig. 21
def fig21(figdir: Path) -> dict:
    """Fig. 21: LQ-MPC constraint handling, QP on the MCAS (n_c = 40) against plain saturation."""
    fname = "fig21_lqmpc_constraints.png"
    title = "Fig. 21 — LQ-MPC: constraint handling, QP on the MCAS against saturation"
    A = 10.0
    p_qp = {"constrained": True, "nc": 40}
    p_sat = {"constrained": False}
    umax = LQMPC_PAPER["umax"]
    tq = _run("lqmpc", p_qp, amplitude=A)
    ts_ = _run("lqmpc", p_sat, amplitude=A)
    rows = controllers.build("lqmpc", p_qp).params["mcas_rows"]
    dy = np.abs(tq.y[:, 0] - ts_.y[:, 0])
    du = np.abs(tq.u[:, 0] - ts_.u[:, 0])
    mq, ms = _metrics(tq), _metrics(ts_)
    nsat_q = int(np.sum(np.abs(tq.u[:, 0]) >= umax - 1e-9))
    nsat_s = int(np.sum(np.abs(ts_.u[:, 0]) >= umax - 1e-9))
    # The same comparison on a 30 rad step, where the state starts outside the MCAS (QP infeasible).
    tq30 = _run("lqmpc", p_qp, amplitude=30.0, duration=5.0)
    ts30 = _run("lqmpc", p_sat, amplitude=30.0, duration=5.0)

    fig, (a1, a2, a3) = plt.subplots(1, 3, figsize=(16, 5))
    a1.plot(tq.t, tq.ref[:, 0], "k--", lw=1, label="set point")
    a1.plot(tq.t, tq.y[:, 0], color="tab:blue", lw=3, alpha=0.6, label=f"QP on the MCAS, n_c = 40 ({rows} rows)")
    a1.plot(ts_.t, ts_.y[:, 0], color="tab:red", lw=1.2, ls="--", label="saturation only, n_c = 1")
    _style(a1, "time [s]", "wheel angle [rad]", loc="lower right")
    a1.set_title(f"(a) output, {A:g} rad step, linear model", fontsize=10)
    a2.step(tq.t, tq.u[:, 0], where="post", color="tab:blue", lw=3, alpha=0.6, label=f"QP ({nsat_q} samples at 12 V)")
    a2.step(ts_.t, ts_.u[:, 0], where="post", color="tab:red", lw=1.2, ls="--",
            label=f"saturation ({nsat_s} samples at 12 V)")
    _style(a2, "time [s]", "voltage [V]", loc="upper right")
    a2.set_title("(b) input", fontsize=10)
    floor = 1e-17
    a3.semilogy(tq.t, np.maximum(dy, floor), color="tab:purple", lw=1, label=f"|Δy|, max {dy.max():.1e} rad")
    a3.semilogy(tq.t, np.maximum(du, floor), color="tab:gray", lw=1, label=f"|Δu|, max {du.max():.1e} V")
    a3.set_ylim(floor / 2, 1.0)
    _style(a3, "time [s]", "|QP − saturation|", loc="upper right")
    a3.set_title("(c) difference (floored at 1e-17)", fontsize=10)
    for a in (a1, a2, a3):
        a.set_xlim(0.6, tq.t[-1])
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    _save(fig, figdir, fname, title)

    numbers = {"amplitude_rad": A, "nc_qp": 40, "mcas_rows": rows, "mcas_rows_paper": MCAS_ROWS_NC40,
               "max_diff_output_rad": float(dy.max()), "max_diff_input_v": float(du.max()),
               "fallbacks_qp": int(tq.fallbacks[0]), "fallbacks_saturation": int(ts_.fallbacks[0]),
               "saturated_samples_qp": nsat_q, "saturated_samples_saturation": nsat_s,
               "qp": {k: mq[k] for k in ("rise_time_s", "settling_time_s", "overshoot_pct", "max_abs_input_v")},
               "saturation": {k: ms[k] for k in ("rise_time_s", "settling_time_s", "overshoot_pct", "max_abs_input_v")},
               "step30": {"max_diff_output_rad": float(np.max(np.abs(tq30.y[:, 0] - ts30.y[:, 0]))),
                          "fallbacks_qp": int(tq30.fallbacks[0])}}
    same = dy.max() < 1e-6
    comment = (f"On a {A:g} rad step the input saturates at 12 V for {nsat_q} samples; the QP on the MCAS "
               f"(n_c = 40, {rows} rows against the paper's {MCAS_ROWS_NC40}) and plain saturation give outputs "
               f"{dy.max():.1e} rad apart (inputs {du.max():.1e} V) with {int(tq.fallbacks[0])} QP fallbacks, "
               + ("the same results, as the paper found" if same else "not the same results the paper found")
               + f"; on a 30 rad step the QP is infeasible for the first {numbers['step30']['fallbacks_qp']} samples "
               f"(saturated law as fallback) and the outputs still agree to "
               f"{numbers['step30']['max_diff_output_rad']:.1e} rad.")
    return _result("fig21", figdir, fname, title, numbers, comment)


# ----------------------------------------------------------------------------- Figs. 22, 23
@functools.lru_cache(maxsize=1)
def _three_linear():
    """The three controllers on the 1 rad step, linear model (runs once; the traces are deterministic)."""
    traces = {n: _run(n) for n in ("pid", "gpc", "lqmpc")}
    rows = {}
    for n, tr in traces.items():
        rows[n] = _metrics(tr)
    for n, row in rows.items():
        row["input_benefit_pct"] = 100 * (1 - row["max_abs_input_v"] / rows["pid"]["max_abs_input_v"])
        row["input_energy_benefit_pct"] = 100 * (1 - row["input_energy_v2s"] / rows["pid"]["input_energy_v2s"])
    return traces, rows


def _table4_numbers(rows: dict) -> dict:
    return {n: {**row, "paper": TABLE4[n]} for n, row in rows.items()}


def fig22(figdir: Path) -> dict:
    """Fig. 22: outputs of PID, GPC and LQ-MPC on the 1 rad step (linear model, as the paper's Matlab figure)."""
    fname = "fig22_outputs.png"
    title = "Fig. 22 — Comparison of step responses: outputs (linear model)"
    traces, rows = _three_linear()
    fig, ax = plt.subplots(figsize=(9, 5.5))
    ax.plot(traces["pid"].t, traces["pid"].ref[:, 0], "k--", lw=1, label="set point")
    for n, tr in traces.items():
        r = rows[n]
        ax.plot(tr.t, tr.y[:, 0], color=COLORS[n], lw=1.8,
                label=f"{CONTROLLER_LABELS[n]}: rise {r['rise_time_s']:.2f} s (paper {TABLE4[n]['rise_time_s']:.2f}), "
                      f"settling {r['settling_time_s']:.2f} s ({TABLE4[n]['settling_time_s']:.2f})")
    ax.set_xlim(0.6, traces["pid"].t[-1])
    _style(ax, "time [s]", "wheel angle [rad]", loc="lower right")
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    _save(fig, figdir, fname, title)
    dr = {n: rows[n]["rise_time_s"] - TABLE4[n]["rise_time_s"] for n in rows}
    ds = {n: rows[n]["settling_time_s"] - TABLE4[n]["settling_time_s"] for n in rows}
    numbers = {"table4": _table4_numbers(rows), "rise_diff_vs_paper_s": dr, "settling_diff_vs_paper_s": ds,
               "max_overshoot_pct": max(r["overshoot_pct"] for r in rows.values())}
    ok = all(abs(v) <= 0.05 for v in dr.values()) and numbers["max_overshoot_pct"] <= 1.0
    faster = all(rows[n]["rise_time_s"] < rows["pid"]["rise_time_s"] and
                 rows[n]["settling_time_s"] < rows["pid"]["settling_time_s"] for n in ("gpc", "lqmpc"))
    # Anticipation: the MPC outputs leave 0 before the step (by 1 % of it), the PID's cannot.
    k0 = int(round(STEP["t0"] / TS))
    early = {n: bool(np.abs(traces[n].y[k0, 0]) > 0.01 * STEP["amplitude"]) for n in traces}
    numbers["moves_before_step"] = early
    comment = ("Rise times " + ", ".join(f"{CONTROLLER_LABELS[n]} {rows[n]['rise_time_s']:.2f} s "
                                         f"({TABLE4[n]['rise_time_s']:.2f})" for n in rows)
               + " and settling times " + ", ".join(f"{rows[n]['settling_time_s']:.2f} s "
                                                    f"({TABLE4[n]['settling_time_s']:.2f})" for n in rows)
               + f" (paper's Table 4 in brackets), overshoot at most {numbers['max_overshoot_pct']:.2f} %: "
               + ("within 0.05 s of the paper's rise times" if ok else
                  "outside the 0.05 s / 1 % bands of the paper's values")
               + ("; both MPCs anticipate the step and settle faster than the PID, as in the paper."
                  if faster and early["gpc"] and early["lqmpc"] and not early["pid"] else
                  "; the MPCs do not both anticipate the step and beat the PID, unlike the paper."))
    return _result("fig22", figdir, fname, title, numbers, comment)


def fig23(figdir: Path) -> dict:
    """Fig. 23: inputs of PID, GPC and LQ-MPC on the 1 rad step (linear model)."""
    from .paper import ENERGY_BENEFIT_CLAIM_PCT

    fname = "fig23_inputs.png"
    title = "Fig. 23 — Comparison of step responses: inputs (linear model)"
    traces, rows = _three_linear()
    fig, ax = plt.subplots(figsize=(9, 5.5))
    for n, tr in traces.items():
        r = rows[n]
        ben = ("ref." if n == "pid" else
               f"benefit {r['input_benefit_pct']:.0f} % (paper {TABLE4[n]['input_benefit_pct']:.0f})")
        ax.step(tr.t, tr.u[:, 0], where="post", color=COLORS[n], lw=1.6,
                label=f"{CONTROLLER_LABELS[n]}: max {r['max_abs_input_v']:.2f} V "
                      f"(paper {TABLE4[n]['max_abs_input_v']:g}), {ben}")
    ax.set_xlim(0.6, 2.5)
    _style(ax, "time [s]", "voltage [V]", loc="upper right")
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    _save(fig, figdir, fname, title)
    numbers = {"table4": _table4_numbers(rows), "energy_benefit_claim_pct": ENERGY_BENEFIT_CLAIM_PCT,
               "max_input_rel_diff_vs_paper": {n: rows[n]["max_abs_input_v"] / TABLE4[n]["max_abs_input_v"] - 1
                                               for n in rows}}
    g, lq = rows["gpc"], rows["lqmpc"]
    ok = all(abs(numbers["max_input_rel_diff_vs_paper"][n]) <= 0.10 for n in rows) and all(
        abs(rows[n]["input_benefit_pct"] - TABLE4[n]["input_benefit_pct"]) <= 5 for n in ("gpc", "lqmpc"))
    comment = (f"Peak inputs PID {rows['pid']['max_abs_input_v']:.2f} V (saturated), GPC {g['max_abs_input_v']:.2f} V, "
               f"LQ-MPC {lq['max_abs_input_v']:.2f} V against the paper's 12, 3.1 and 2.44 V: input benefits "
               f"{g['input_benefit_pct']:.0f} % and {lq['input_benefit_pct']:.0f} % (paper 74 and 80) and input-energy "
               f"benefits {g['input_energy_benefit_pct']:.0f} % and {lq['input_energy_benefit_pct']:.0f} % ("
               + ("more than" if min(g["input_energy_benefit_pct"], lq["input_energy_benefit_pct"])
                  >= ENERGY_BENEFIT_CLAIM_PCT else "short of")
               + f" the paper's \"up to {ENERGY_BENEFIT_CLAIM_PCT:.0f} %\"); "
               + ("within 10 % / 5 points of the paper, " if ok else "outside the 10 % / 5 point bands of the paper, ")
               + ("and the LQ-MPC input is below the GPC's, as the paper observes."
                  if lq["max_abs_input_v"] < g["max_abs_input_v"] else "but the LQ-MPC input is not below the GPC's."))
    return _result("fig23", figdir, fname, title, numbers, comment)


#: Every figure function, in report order.
ALL = [fig05_06, fig08, fig09, fig10, fig11, fig12, fig13, fig14, fig15, fig16, fig17, fig18, fig19, fig20,
       fig21, fig22, fig23]


def run_all(figdir: Path) -> list[dict]:
    """Run every figure into ``figdir`` (created if missing); return their dicts in report order."""
    figdir = Path(figdir)
    figdir.mkdir(parents=True, exist_ok=True)
    return [fn(figdir) for fn in ALL]


def main(argv=None) -> int:
    import argparse
    import json
    import time

    ap = argparse.ArgumentParser(description="Reproduce the paper's figures (PNG + numbers).")
    ap.add_argument("out", nargs="?", default="out", help="output directory; figures go to OUT/figures")
    args = ap.parse_args(argv)
    figdir = Path(args.out) / "figures"
    figdir.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    res = []
    for fn in ALL:
        t = time.perf_counter()
        res.append(fn(figdir))
        print(f"{res[-1]['id']:9} {time.perf_counter() - t:6.2f} s  {res[-1]['file']}")
        print(f"          {res[-1]['comment']}")
    (Path(args.out) / "figures.json").write_text(json.dumps(res, indent=1, sort_keys=True))
    print(f"{len(res)} figures in {time.perf_counter() - t_all:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
