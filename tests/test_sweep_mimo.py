"""Sweeps run the coupled LQ-MPC (one law for both wheels) like any other controller."""
from __future__ import annotations

import pyarrow.parquet as pq

from wmr_sim.sweep import parse_spec, run_sweep


def test_lqmpc_mimo_in_a_sweep(tmp_path):
    spec = parse_spec({"sweep": {"name": "mimo", "seed": 0},
                       "grid": {"controller": ["lqmpc", "lqmpc-mimo"], "lqmpc-mimo": {"wh": [0.0, 4.0]}},
                       "base": {"setpoint": {"kind": "step", "t0": 0.3, "duration": 1.0},
                                "plant": {"kind": "mujoco"}, "lqmpc-mimo": {"observer": "output"}}})
    res = run_sweep(spec, tmp_path / "o", executor="local", workers=1, show_progress=False)
    assert res.failed == 0 and res.ok == res.total
    rows = pq.read_table(tmp_path / "o" / "runs.parquet").to_pylist()
    by = {(r["controller"], r.get("lqmpc-mimo.wh")): r for r in rows}
    # wh = 0 with the paper's observer: the coupled law is two SISO laws, equal to the decoupled LQ-MPC.
    lq = [r for r in rows if r["controller"] == "lqmpc"][0]
    mimo0 = by[("lqmpc-mimo", 0.0)]
    assert mimo0["rise_time_s_left"] == lq["rise_time_s_left"]
    assert '"wh": 0.0' in mimo0["controller_params_json"]
