"""Sweep reliability promised in docs/sweeps.md and the runner's docstring, and not tested elsewhere:

- odometer noise is seeded per run (by ``seed``, and by ``[seed, sample]`` in a population), so a noisy
  sweep is bit-identical across processes and executors, and each run's noise is the documented stream;
- a dask worker that dies mid-sweep loses nothing and doubles nothing (its runs are retried or stored);
- a second Ctrl-C stops the sweep at once, exit 130, without waiting for the running batches.

Every child process and cluster started here is stopped here.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from wmr_sim.sweep import expand, load_spec, run_sweep
from test_sweep import _comparable, _rows, _traces, _write  # noqa: F401 - the shared sweep helpers
from wmr_sim.sweep.runner import NONDETERMINISTIC  # noqa: F401

def _spec(name: str, seed: int, batch_size: int, base: str, samples: int, mass=(0.8, 1.2), grid: str = "") -> str:
    """A sweep spec: [sweep] name, seed, batch size; [base] and [grid] lines; ``samples`` draws of the mass."""
    return (f'[sweep]\nname = "{name}"\nseed = {seed}\nbatch_size = {batch_size}\n\n[base]\n{base}\n'
            + (f"\n[grid]\n{grid}\n" if grid else "")
            + f"\n[random]\nsamples = {samples}\nmodel.mass_scale = {{ uniform = [{mass[0]}, {mass[1]}] }}\n")


#: 2 x 2 x 2 = 8 runs, each with its own noise stream.
NOISY = _spec("noisy", 11, 3, 'setpoint = { kind = "step", t0 = 0.2, duration = 0.6 }\nodometer.noise_std_counts = 2.0',
              2, (0.9, 1.1), 'controller = ["pid", "lqmpc"]\nseed = [1, 2]')


def _assert_same_rows(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for rid in a:
        for k, x in a[rid].items():
            y = b[rid][k]
            if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
                continue
            assert x == y, (rid, k, x, y)


def _assert_same_traces(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for rid in a:
        assert a[rid].keys() == b[rid].keys()
        for k, x in a[rid].items():
            y = b[rid][k]
            assert x.dtype == y.dtype and x.shape == y.shape, (rid, k)
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), (rid, k)


# -- odometer noise --------------------------------------------------------------------------------------
def test_noisy_sweep_is_bit_identical_across_processes_and_executors_and_seeded_as_documented(tmp_path):
    spec_path = _write(tmp_path, NOISY)
    inline = run_sweep(spec_path, tmp_path / "inline", executor="inline", show_progress=False)
    local = run_sweep(spec_path, tmp_path / "local", executor="local", workers=2, batch_size=2,
                      show_progress=False)
    assert (inline.ran, inline.ok, local.ran, local.ok, local.lost) == (8, 8, 8, 8, 0)
    _assert_same_rows(_comparable(_rows(tmp_path / "inline")), _comparable(_rows(tmp_path / "local")))
    traces = _traces(tmp_path / "inline")
    _assert_same_traces(traces, _traces(tmp_path / "local"))

    # The noise is there: the measured angle is not the quantised true angle, and two seeds of the same
    # robot and controller draw different noise.
    runs = {r["run_id"]: r["config"] for r in expand(load_spec(spec_path))}
    by = {(c["controller"], c["seed"], c["sample"]): rid for rid, c in runs.items()}
    a, b = traces[by[("pid", 1, 0)]], traces[by[("pid", 2, 0)]]
    assert not np.array_equal(a["y"], b["y"])

    # Outside reference for the seeding: the documented stream, drawn here with numpy directly. The
    # plant is built by hand with np.random.default_rng([seed, sample]) (a population) and the run
    # repeated in this process: the sweep's stored trace must be that run, bit for bit.
    from controllers import build_loop
    from wmr_sim.loop import run_closed_loop
    from wmr_sim.plants import MujocoPlant
    from wmr_sim.run import RunDef
    from wmr_sim.run.simulate import make_edit, robot_params
    for key in (("pid", 1, 0), ("lqmpc", 2, 1)):
        rid = by[key]
        rd = RunDef.from_keys(runs[rid])
        seed, sample = key[1], key[2]
        plant = MujocoPlant(robot_params(rd), edit=make_edit(rd.model_edits),
                            rng=np.random.default_rng([seed, sample]))
        assert plant.params.odometer.noise_std_counts == 2.0
        tr = run_closed_loop(plant, build_loop(rd.controller_ref, rd.tuning), rd.reference())
        assert np.array_equal(tr.counts, traces[rid]["counts"]), key
        assert np.array_equal(tr.y, traces[rid]["y"]), key
        # ... and not the stream of another seed (the check can fail).
        other = MujocoPlant(robot_params(rd), edit=make_edit(rd.model_edits),
                            rng=np.random.default_rng([seed + 1, sample]))
        tr2 = run_closed_loop(other, build_loop(rd.controller_ref, rd.tuning), rd.reference())
        assert not np.array_equal(tr2.counts, traces[rid]["counts"]), key


# -- a dask worker dies mid-sweep --------------------------------------------------------------------------
#: 36 runs in 18 batches of 2.
DASK_SPEC = _spec("workerdeath", 5, 2, 'setpoint = { kind = "step", t0 = 0.2, duration = 1.5 }', 12,
                  grid='controller = ["pid", "gpc", "lqmpc"]')


@pytest.fixture()
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                       dashboard_address=None, silence_logs=50)
    client = distributed.Client(cluster)
    try:
        client.wait_for_workers(2, timeout=60)
        yield cluster, client
    finally:
        client.close()
        cluster.close()


def _kill_a_busy_worker(client, out: Path, total: int, seen: dict) -> None:
    """Once results land, SIGKILL a worker process that is running a task (the sweep is not done)."""
    t = time.monotonic()
    while time.monotonic() - t < 120:
        n = len(list((out / "traces").glob("*.npz"))) if (out / "traces").is_dir() else 0
        if n >= 4:
            busy = [w for w, tasks in client.processing().items() if tasks]
            if busy:
                pids = client.run(os.getpid, workers=[busy[0]])
                pid = pids[busy[0]]
                seen.update(stored_before=n, worker=busy[0], pid=pid,
                            tasks=list(client.processing()[busy[0]]))
                os.kill(pid, signal.SIGKILL)
                return
        if n >= total:
            break
        time.sleep(0.02)
    seen["missed"] = True


def test_dask_worker_killed_mid_sweep_loses_and_doubles_nothing(tmp_path, dask_cluster):
    cluster, client = dask_cluster
    spec = _write(tmp_path, DASK_SPEC)
    out = tmp_path / "dask"
    total = len(expand(load_spec(spec)))
    seen: dict = {}
    killer = threading.Thread(target=_kill_a_busy_worker, args=(client, out, total, seen), daemon=True)
    killer.start()
    port = cluster.scheduler_address.rsplit(":", 1)[1]
    res = run_sweep(spec, out, executor=f"dask://127.0.0.1:{port}", show_progress=False)
    killer.join(timeout=30)
    print(f"\nkilled worker {seen.get('worker')} (pid {seen.get('pid')}) running {seen.get('tasks')} after "
          f"{seen.get('stored_before')} of {total} runs were stored; lost {res.lost}, ran {res.ran}")
    assert not seen.get("missed") and seen.get("pid"), seen
    assert seen["stored_before"] < total                    # killed mid-sweep
    rows = _rows(out)
    ids = [r["run_id"] for r in rows]
    assert len(ids) == len(set(ids))                        # nothing doubled
    # Nothing lost: every run is stored (retried on the other worker, or stored as failed).
    assert (res.lost, len(rows)) == (0, total), (res.lost, len(rows), res.errors, seen)
    assert set(ids) == {r["run_id"] for r in expand(load_spec(spec))}
    ok = {r["run_id"] for r in rows if r["status"] == "ok"}
    assert {p.stem for p in (out / "traces").glob("*.npz")} == ok
    # A retried run gives the same result as anywhere else.
    ref = run_sweep(spec, tmp_path / "inline", executor="inline", show_progress=False)
    assert ref.ok == total
    _assert_same_rows(_comparable(_rows(tmp_path / "inline")), _comparable(rows))


# -- the second Ctrl-C ---------------------------------------------------------------------------------------
def _default_sigint():
    # As in tests/test_sweep.py: a test run started in the background inherits SIGINT ignored; give the
    # sweep the disposition of a terminal.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


#: 2 batches of 40 runs of 12 s: each batch takes far longer than the 'at once' bound below.
LONG_BATCHES = _spec("long", 2, 40, 'controller = "gpc"\nsetpoint = { kind = "step", t0 = 0.5, duration = 12.0 }', 80)


def _ready_workers(pid: int) -> int:
    """Worker processes of ``pid`` that ignore SIGINT, i.e. whose initializer (worker_init) has run (Linux /proc):
    until then they only hold it blocked, inherited from the spawn."""
    n = 0
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            status = Path(f"/proc/{d}/status").read_text()
            cmd = Path(f"/proc/{d}/cmdline").read_bytes()
        except OSError:
            continue
        ppid = int(re.search(r"PPid:\s+(\d+)", status).group(1))
        if ppid == pid and b"spawn_main" in cmd:
            ignored = int(re.search(r"SigIgn:\s+([0-9a-f]+)", status).group(1), 16)
            n += bool(ignored & (1 << (signal.SIGINT - 1)))
    return n


@contextlib.contextmanager
def _running_sweep(tmp_path: Path, text: str):
    """A sweep of the spec ``text`` in a child with a terminal's SIGINT disposition: (process, output folder).
    The child is killed (its whole session) if a test leaves it running."""
    spec, out = _write(tmp_path, text), tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "experiments.cli", "sweep", str(spec), "--out", str(out),
                             "--workers", "2", "--quiet"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            preexec_fn=_default_sigint)
    try:
        yield proc, out
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()


def _wait_for(cond, proc, timeout: float, what: str) -> None:
    t = time.monotonic()
    while not cond():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t < timeout, what
        time.sleep(0.02)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads worker signal masks from /proc")
def test_second_ctrl_c_stops_at_once_with_exit_130(tmp_path):
    with _running_sweep(tmp_path, LONG_BATCHES) as (proc, out):
        # Both workers initialised (they ignore SIGINT from then on) and running their first batch.
        _wait_for(lambda: _ready_workers(proc.pid) >= 2, proc, 120, "the workers did not start")
        time.sleep(0.5)
        os.killpg(proc.pid, signal.SIGINT)                 # first Ctrl-C: finish the running batches ...
        time.sleep(0.5)
        assert proc.poll() is None                          # ... which it is doing
        t_second = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)                 # second Ctrl-C: stop now
        _, err = proc.communicate(timeout=60)
        waited = time.monotonic() - t_second
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    assert "interrupted" in err
    # At once, shown without a clock: no batch (40 runs of 12 s simulated, ~12 s of work) had finished, so none is stored; a
    # sweep that waited for its running batches would have stored them.
    print(f"\nexit {waited:.2f} s after the second Ctrl-C")
    rows = _rows(out) if (out / "runs.parquet").is_file() else []
    assert len(rows) == 0, len(rows)
    assert not list(out.rglob("*.tmp"))
    m = json.loads((out / "manifest.json").read_text())
    assert m["sessions"][-1]["status"] == "interrupted"


#: 2 batches of 4: both handed to the two workers at once.
SHORT = _spec("short", 4, 4, 'controller = "gpc"\nsetpoint = { kind = "step", t0 = 0.2, duration = 1.0 }', 8)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads worker signal masks from /proc")
def test_first_ctrl_c_while_local_workers_start_still_stores_the_running_batches(tmp_path):
    with _running_sweep(tmp_path, SHORT) as (proc, out):
        _wait_for(lambda: (out / "manifest.json").is_file(), proc, 60, "the sweep did not start")
        # The workers are spawned with SIGINT ignored (before their initializer runs): a Ctrl-C that
        # arrives while they import does not kill them. Measured before the fix: 80 of 80 runs lost.
        _wait_for(lambda: _ready_workers(proc.pid) >= 1, proc, 60, "no worker started")
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "lost a batch" not in err, err
    assert len(_rows(out)) == 8                          # both batches were running: both finish, stored


@pytest.mark.skipif(not hasattr(signal, "pthread_sigmask"), reason="needs POSIX signal masks")
def test_a_ctrl_c_while_local_workers_are_spawned_reaches_the_parent_and_not_the_worker():
    """The window in which local workers are spawned: a Ctrl-C there is handled by the parent's handler
    (it was ignored before, and a sweep interrupted then ran to its end with exit 0, as CI saw once), and a
    process started there inherits SIGINT blocked, so it cannot die of it before worker_init runs."""
    from wmr_sim.sweep.runner import _sigint_held
    seen = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    try:
        with _sigint_held():
            child = subprocess.run([sys.executable, "-c", "print(open('/proc/self/status').read())"],
                                   capture_output=True, text=True, check=True).stdout
            os.kill(os.getpid(), signal.SIGINT)
        t = time.monotonic()
        while not seen and time.monotonic() - t < 5:
            time.sleep(0.01)
    finally:
        signal.signal(signal.SIGINT, old)
    assert seen == [signal.SIGINT]
    blocked = int(re.search(r"SigBlk:\s+([0-9a-f]+)", child).group(1), 16)
    assert blocked & (1 << (signal.SIGINT - 1))
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, set())   # unblocked after the window
