"""The paper's figures (experiments/figures.py): every figure runs, saves a real PNG and returns
finite numbers, and the physics the figures claim is checked here by independent runs.

References: Huynh, Verlinden, Vande Wouwer (2017), Figs. 5-23 and Table 4.
"""
from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

import controllers
from conftest import float_leaves
from experiments import figures
from experiments.paper import K as K_PAPER_EQ5
from experiments.paper import PID_PHASE_MARGIN_DEG, TABLE4
from wmr_sim import setpoints
from wmr_sim.loop import run_closed_loop
from wmr_sim.metrics import overshoot_pct
from wmr_sim.plants import LinearPlant, MujocoPlant

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _run(name, plant, params, ref):
    return run_closed_loop(plant, [controllers.build(name, params), controllers.build(name, params)], ref)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Run every figure once into a fresh directory; keep the wall time."""
    figdir = tmp_path_factory.mktemp("report") / "figures"
    figdir.mkdir()
    t0 = time.perf_counter()
    res = [fn(figdir) for fn in figures.ALL]
    wall = time.perf_counter() - t0
    return {"figdir": figdir, "list": res, "by_id": {r["id"]: r for r in res}, "wall_s": wall}



# ----------------------------------------------------------------------------- every figure
def test_all_in_report_order_with_unique_ids(results):
    ids = [r["id"] for r in results["list"]]
    assert len(ids) == len(set(ids)) == len(figures.ALL)
    expected = ["fig05_06", "fig08", "fig09", "fig10", "fig11", "fig12", "fig13", "fig14", "fig15", "fig16",
                "fig17", "fig18", "fig19", "fig20", "fig21", "fig22", "fig23"]
    assert ids == expected


def test_whole_set_is_fast(results):
    # Goal: well under 90 s on a 2-core machine (typically ~10-20 s).
    assert results["wall_s"] < 90.0, f"all figures took {results['wall_s']:.1f} s"


@pytest.mark.parametrize("fid", ["fig05_06", "fig08", "fig09", "fig10", "fig11", "fig12", "fig13", "fig14",
                                 "fig15", "fig16", "fig17", "fig18", "fig19", "fig20", "fig21", "fig22", "fig23"])
def test_png_numbers_and_comment(results, fid):
    r = results["by_id"][fid]
    assert set(r) == {"id", "file", "title", "numbers", "comment"}
    # file is relative to figdir's parent and the PNG is real and non-trivial
    assert r["file"].startswith(results["figdir"].name + "/") and r["file"].endswith(".png")
    png = results["figdir"].parent / r["file"]
    assert png.is_file()
    data = png.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 10_000, f"{png.name}: {len(data)} bytes"
    # titled with the paper figure it reproduces
    num = fid[3:].split("_")[0].lstrip("0")
    assert r["title"].startswith("Fig"), r["title"]
    assert num in r["title"]
    # numbers: JSON-ready, every float finite (undefined values are None, never nan)
    json.dumps(r["numbers"])
    leaves = list(float_leaves(r["numbers"]))
    assert leaves, "no numbers"
    bad = [(p, v) for p, v in leaves if not math.isfinite(v)]
    assert not bad, bad
    # a computed comment: a sentence with numbers in it
    assert isinstance(r["comment"], str) and len(r["comment"]) > 40
    assert any(ch.isdigit() for ch in r["comment"])


def test_deterministic(tmp_path):
    """Two runs of the same figure give identical numbers (no randomness)."""
    a = figures.fig13(tmp_path)
    b = figures.fig13(tmp_path)
    assert a["numbers"] == b["numbers"] and a["comment"] == b["comment"]


# ----------------------------------------------------------------------------- physics checks
def test_fig05_06_identification(results):
    n = results["by_id"]["fig05_06"]["numbers"]
    assert abs(n["K_rad_s_per_v"] / K_PAPER_EQ5 - 1) < 0.05
    assert abs(n["tau_s"] / 0.09 - 1) < 0.05
    assert n["n_steps"] == 24 and len(n["per_step"]) == 24       # 12 steps x 2 wheels
    f = n["fit_10_11"]
    assert f["speed_residual_rms_rad_s"] < 0.05 * f["speed_rise_rad_s"]


def test_fig08_phase_margins(results):
    n = results["by_id"]["fig08"]["numbers"]
    assert abs(n["pm_continuous_deg"] - PID_PHASE_MARGIN_DEG) < 1.0
    # discrete law loses the ZOH half-sample delay and more; Tustin only about the ZOH loss
    assert n["pm_discrete_deg"] < n["pm_tustin_deg"] < n["pm_continuous_deg"]
    assert abs((n["pm_continuous_deg"] - n["pm_tustin_deg"]) - n["zoh_half_sample_phase_loss_deg"]) < 1.0


@pytest.mark.parametrize("fid", ["fig09", "fig15", "fig19"])
def test_linear_and_mujoco_nearly_identical(results, fid):
    n = results["by_id"][fid]["numbers"]
    assert n["rms_diff_rad"] < 0.03
    assert abs(n["rise_time_linear_s"] - n["rise_time_mujoco_s"]) < 0.05


def test_fig10_one_step_prediction_is_exact_on_the_design_model():
    """On the linear plant (= the GPC's model) the first predicted output is the next closed-loop sample."""
    k0 = 100
    tr, pred = figures._gpc_with_predictions(None, [k0 - 18, k0])
    for k in (k0 - 18, k0):
        assert pred[k]["y"][0] == pytest.approx(tr.y[k + 1, 0], abs=1e-9)
        assert pred[k]["u"][0] == pytest.approx(tr.u[k, 0], abs=1e-9)


def test_fig10_gap(results):
    n = results["by_id"]["fig10"]["numbers"]
    assert n["ny"] == 28
    assert 0 < n["rms_gap_at_step_rad"] < 1.0


def test_fig11_short_horizon_diverges(results):
    n = results["by_id"]["fig11"]["numbers"]
    ny_bad = n["ny_unstable_shown"]
    assert ny_bad is not None and ny_bad < 28
    assert n["per_ny"][str(ny_bad)]["unstable"] and not n["per_ny"]["28"]["unstable"]
    # Independent run: the linear loop without the 12 V bound over 20 s exceeds 10x the 1 rad set point,
    # with a growing error envelope.
    ref = setpoints.step(1.0, 1.0, 20.0)
    tr = _run("gpc", LinearPlant(), {"ny": ny_bad, "umax": 1e6}, ref)
    y, t = tr.y[:, 0], tr.t
    assert np.max(np.abs(y)) > 10.0
    e = np.abs(y - 1.0)
    assert e[t >= 16].max() > 2 * e[(t >= 2) & (t < 6)].max()
    # ... while the paper's n_y = 28 settles on the same run.
    tr28 = _run("gpc", LinearPlant(), {"ny": 28, "umax": 1e6}, ref)
    assert abs(tr28.y[-1, 0] - 1.0) < 1e-6


def test_fig12_cost_against_na(results):
    n = results["by_id"]["fig12"]["numbers"]
    J = dict(zip(n["na"], n["J"]))
    assert J[18] < J[0]
    assert n["argmin_na"] > 18                         # the paper picks n_a before J settles
    # Independent recomputation of Eq. (19) over the closed-loop run for n_a = 0 and 18.
    ref = setpoints.step(1.0, 1.0, 4.0)
    for na in (0, 18):
        tr = _run("gpc", LinearPlant(), {"na": na}, ref)
        e = tr.ref[:, 0] - tr.y[:, 0]
        du = np.diff(tr.u[:, 0], prepend=0.0)
        assert J[na] == pytest.approx(np.sum(e ** 2) + 1.0 * np.sum(du ** 2), rel=1e-9)


def test_fig13_overshoot_grows_with_nu(results):
    n = results["by_id"]["fig13"]["numbers"]
    ov = n["overshoot_pct"]
    assert all(b >= a for a, b in zip(ov, ov[1:]))
    assert ov[0] < 1.0
    tr = _run("gpc", LinearPlant(), {"nu": 8}, setpoints.step(1.0, 1.0, 4.0))
    assert overshoot_pct(tr.y[:, 0], 1.0) == pytest.approx(ov[-1], rel=1e-9)


def test_fig14_larger_lambda_softer_input(results):
    umax = results["by_id"]["fig14"]["numbers"]["max_input_v"]
    assert all(b <= a for a, b in zip(umax, umax[1:]))


def test_fig16_constrained_not_worse_than_unconstrained(results):
    n = results["by_id"]["fig16"]["numbers"]["mujoco"]
    c, u = n["constrained"], n["unconstrained"]
    assert c["overshoot_odometer_pct"] <= u["overshoot_odometer_pct"]
    assert c["peak_slip_rad"] > 0.0                  # slip shows at 12 V
    # Independent MuJoCo run of the constrained law: small odometer overshoot; the wheels slip (the
    # odometers do not), so the true wheel angle overshoots more than the odometer.
    tr = _run("gpc", MujocoPlant(), {"constrained": True}, setpoints.step(30.0, 1.0, 6.0))
    ov = overshoot_pct(tr.y[:, 0], 30.0)
    assert ov == pytest.approx(c["overshoot_odometer_pct"], abs=1e-9)
    assert ov < 1.0
    slip = np.max(np.abs(tr.theta[:, 0] - tr.y[:, 0]))
    assert slip > 30.0 * ov / 100.0                   # the slip is larger than the odometer's overshoot
    assert overshoot_pct(tr.theta[:, 0], 30.0) > ov   # and shows as overshoot of the true wheel angle


def test_fig21_qp_and_saturation_agree(results):
    n = results["by_id"]["fig21"]["numbers"]
    assert n["max_diff_output_rad"] < 1e-6
    assert n["saturated_samples_qp"] > 0            # the step does saturate 12 V
    # Independent runs of the two modes.
    ref = setpoints.step(10.0, 1.0, 4.0)
    tq = _run("lqmpc", LinearPlant(), {"constrained": True, "nc": 40}, ref)
    ts = _run("lqmpc", LinearPlant(), {"constrained": False}, ref)
    assert np.max(np.abs(tq.y[:, 0] - ts.y[:, 0])) < 1e-6
    assert np.max(np.abs(tq.u[:, 0])) == pytest.approx(12.0)
    assert int(tq.fallbacks[0]) == n["fallbacks_qp"]


@pytest.mark.parametrize("fid", ["fig17", "fig20"])
def test_ramps_reach_the_set_point(results, fid):
    n = results["by_id"][fid]["numbers"]
    assert abs(n["mujoco"]["final_error_counts"]) <= 2.0
    assert abs(n["linear"]["final_error_rad"]) < 1e-3
    assert n["mujoco"]["overshoot_counts"] <= 2.0


def test_fig18_r_matches_gpc_near_paper(results):
    n = results["by_id"]["fig18"]["numbers"]
    assert 0.045 / 2 < n["R_best_match_gpc"] < 0.045 * 2


def test_fig22_23_table4(results):
    rows = results["by_id"]["fig22"]["numbers"]["table4"]
    for name, row in rows.items():
        assert abs(row["rise_time_s"] - TABLE4[name]["rise_time_s"]) <= 0.05
        assert row["overshoot_pct"] <= 1.0
    rows = results["by_id"]["fig23"]["numbers"]["table4"]
    assert rows["lqmpc"]["max_abs_input_v"] < rows["gpc"]["max_abs_input_v"] < rows["pid"]["max_abs_input_v"]
    for name in ("gpc", "lqmpc"):
        assert abs(rows[name]["input_benefit_pct"] - TABLE4[name]["input_benefit_pct"]) <= 5.0


def test_no_figure_left_open(results):
    import matplotlib.pyplot as plt
    assert plt.get_fignums() == []
