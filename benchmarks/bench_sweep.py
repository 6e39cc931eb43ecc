"""Benchmark: sweep throughput (runs a minute) of the Monte-Carlo example, local vs dask, 1 vs 2 workers.

Each configuration runs ``experiments/sweeps/montecarlo.toml`` (300 closed-loop runs of
4 s on the MuJoCo robot: the three controllers on 100 perturbed robots) into a fresh
temporary folder, traces and Parquet rows included, and reports:

- end to end: runs / wall time of the whole sweep, executor start-up included;
- steady: the rate between the first 10 % and the end of the runs (start-up excluded).

Goals on a 2-core machine: >= 1000 runs a minute with 2 workers; 2 workers >= 1.7 x one;
dask within 25 % of local. A second table measures what a rerun recording adds to a
4 s run (``record_bodies=True`` plus :func:`wmr_sim.recording.record_trace`).

Usage: python benchmarks/bench_sweep.py [--samples N] [--configs local:1,local:2,dask:1,dask:2]
       [--repeats 3] [--no-recording] [--markdown]
Not a test: timings depend on the machine and on what else runs on it.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "experiments" / "sweeps" / "montecarlo.toml"


def bench_sweep(samples: int | None, configs: list[tuple[str, int]], quiet: bool = True,
                repeats: int = 1) -> list[dict]:
    """Run every configuration ``repeats`` times, interleaved (so drifting load hits all alike); medians."""
    runs = {c: [] for c in configs}
    for r in range(repeats):
        for c in configs:
            runs[c].append(_one(samples, *c, quiet=quiet, tag=f"{r + 1}/{repeats}"))
    out = []
    for c, rs in runs.items():
        med = {k: statistics.median(x[k] for x in rs) for k in ("wall_s", "end_to_end", "steady")}
        out.append({**rs[0], **med, "repeats": len(rs),
                    "steady_all": [round(x["steady"]) for x in rs]})
    return out


def _one(samples, executor, workers, quiet, tag) -> dict:
    """One sweep of the spec into a temporary folder: wall time, end-to-end and steady rates."""
    from wmr_sim.sweep import load_spec, run_sweep
    spec = load_spec(SPEC)
    if samples:
        spec.samples = samples
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        t = time.perf_counter()
        res = run_sweep(spec, Path(tmp) / "out", executor=executor, workers=workers, show_progress=not quiet)
        wall = time.perf_counter() - t
    done = res.timeline                     # (seconds since the start, runs done) after each batch
    steady = float("nan")
    if len(done) >= 2:
        first = next(p for p in done if p[1] >= 0.1 * res.ran)
        if done[-1][0] > first[0]:
            steady = 60.0 * (done[-1][1] - first[1]) / (done[-1][0] - first[0])
    print(f"  [{tag}] {executor:6} x{workers}: {res.ran} runs ({res.failed} failed) in {wall:.1f} s, "
          f"steady {steady:.0f} runs/min", file=sys.stderr)
    return {"executor": executor, "workers": workers, "runs": res.ran, "failed": res.failed, "wall_s": wall,
            "end_to_end": 60.0 * res.ran / wall, "steady": steady, "label": res.executor}


def bench_recording(repeats: int = 20) -> dict:
    import controllers
    from wmr_sim.loop import run_closed_loop
    from wmr_sim.plants import MujocoPlant
    from wmr_sim.setpoints import step

    plant = MujocoPlant()
    ctrls = [controllers.build("gpc"), controllers.build("gpc")]
    ref = step(1.0, 1.0, 4.0)
    plain, bodies, rec = [], [], []
    first = None
    with tempfile.TemporaryDirectory(prefix="bench-rrd-") as tmp:
        from wmr_sim.recording import record_trace      # does not import rerun yet
        tr = run_closed_loop(plant, ctrls, ref, record_bodies=True)
        t1 = time.perf_counter()
        record_trace(Path(tmp) / "first.rrd", tr, plant, name="first")
        first = time.perf_counter() - t1              # rerun import and first stream included
        for i in range(repeats):
            t = time.perf_counter()
            run_closed_loop(plant, ctrls, ref)
            plain.append(time.perf_counter() - t)
            t = time.perf_counter()
            tr = run_closed_loop(plant, ctrls, ref, record_bodies=True)
            bodies.append(time.perf_counter() - t)
            t = time.perf_counter()
            record_trace(Path(tmp) / f"r{i}.rrd", tr, plant, name=f"r{i}")
            rec.append(time.perf_counter() - t)
        size = os.path.getsize(Path(tmp) / "r0.rrd")
    med = statistics.median
    return {"run_ms": 1e3 * med(plain), "bodies_ms": 1e3 * (med(bodies) - med(plain)),
            "record_ms": 1e3 * med(rec), "first_record_ms": 1e3 * first,
            "overhead_pct": 100.0 * (med(bodies) + med(rec) - med(plain)) / med(plain),
            "size_kb": size / 1024, "samples": len(tr.t)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=None, help="random draws (default: the spec's 100 = 300 runs)")
    ap.add_argument("--configs", default="local:1,local:2,dask:1,dask:2",
                    help="comma-separated EXECUTOR:WORKERS (default local:1,local:2,dask:1,dask:2)")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats of each configuration; "
                                                           "the tables give medians (default 3)")
    ap.add_argument("--no-recording", action="store_true", help="skip the recording-overhead measurement")
    ap.add_argument("--markdown", action="store_true", help="print markdown tables")
    ap.add_argument("--progress", action="store_true", help="show the sweeps' progress")
    a = ap.parse_args(argv)
    configs = []
    for item in filter(None, a.configs.split(",")):
        ex, _, n = item.partition(":")
        configs.append((ex.strip(), int(n or 1)))

    print(f"Monte-Carlo sweep {SPEC.relative_to(ROOT)}: closed-loop 4 s MuJoCo runs, "
          f"{os.cpu_count()} CPUs", file=sys.stderr)
    rows = bench_sweep(a.samples, configs, quiet=not a.progress, repeats=a.repeats) if configs else []
    one = {r["executor"]: r for r in rows if r["workers"] == 1}
    local = {r["workers"]: r for r in rows if r["executor"] == "local"}
    head = ["executor", "workers", "runs", "wall [s]", "runs/min end-to-end", "runs/min steady",
            "x vs 1 worker (steady)", "vs local (steady)"]
    widths = [9, 8, 6, 9, 20, 16, 22, 18]

    def line(cells):
        if a.markdown:
            return "| " + " | ".join(str(c) for c in cells) + " |"
        return " ".join(f"{str(c):>{w}}" for c, w in zip(cells, widths))

    print(f"\nmedians of {a.repeats} interleaved repeats")
    print(line(head))
    if a.markdown:
        print("|" + "|".join("---" for _ in head) + "|")
    for r in rows:
        base = one.get(r["executor"])
        sp = f"{r['steady'] / base['steady']:.2f}" if base and r["workers"] > 1 else "-"
        loc = local.get(r["workers"])
        vs = f"{100 * (r['steady'] / loc['steady'] - 1):+.0f} %" if loc and r["executor"] != "local" else "-"
        print(line([r["executor"], r["workers"], r["runs"], f"{r['wall_s']:.1f}", f"{r['end_to_end']:.0f}",
                    f"{r['steady']:.0f}", sp, vs]))
    if not a.no_recording:
        rec = bench_recording()
        print()
        print(f"Recording overhead (4 s GPC run, {rec['samples']} samples, median of 20):")
        print(f"  run {rec['run_ms']:.1f} ms; record_bodies +{rec['bodies_ms']:.1f} ms; record_trace "
              f"{rec['record_ms']:.1f} ms ({rec['size_kb']:.0f} KiB .rrd): +{rec['overhead_pct']:.1f} % "
              f"of the run; first recording in a process {rec['first_record_ms']:.0f} ms (rerun import)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
