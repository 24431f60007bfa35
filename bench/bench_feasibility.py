"""Benchmark: semester feasibility of N targets x 182 nights at 10-minute slots.

Prints the time of :func:`skyaware_sched.feasibility.assess_feasibility` (every correction
method of the instrument) beside a NAIVE baseline: ``forecast_exposures`` called once per
night and method (``night_slots`` per night, all targets), timed on a subset of nights and
scaled linearly to the full range (said so in the output).

Error tables: the packaged neid-hr tables when they exist; otherwise the ANALYTIC test table
of tests/test_tables.py stands in for every method (same lookup cost; labelled).

    python bench/bench_feasibility.py                 # 1000 targets x 182 nights
    python bench/bench_feasibility.py --targets 200 --naive-nights 3
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from datetime import date, timedelta

import numpy as np


def synthetic_targets(n, seed=0):
    """n stars uniform on the sky north of -30 deg, V 4-12, RV -80..80 km/s (seeded)."""
    import pandas as pd
    import tempfile

    from skyaware_sched.targets import read_targets

    rng = np.random.default_rng(seed)
    df = pd.DataFrame({"name": [f"star{i:05d}" for i in range(n)],
                       "ra": rng.uniform(0, 360, n),
                       "dec": np.degrees(np.arcsin(rng.uniform(-0.5, 1.0, n))),
                       "vmag": rng.uniform(4, 12, n), "rv_kms": rng.uniform(-80, 80, n),
                       "exptime_s": rng.choice([600.0, 900.0, 1200.0], n)})
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "targets.csv")
        df.to_csv(path, index=False)
        return read_targets(path)


def tables_for(instrument):
    from skyaware_sched.instruments import load_instrument
    from skyaware_sched.tables import ErrorTable, available_tables, load_table

    inst = load_instrument(instrument)
    have = set(available_tables())
    if all((inst.id, m) in have for m in inst.supported_methods):
        return {m: load_table(inst.id, m) for m in inst.supported_methods}, "packaged"
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
    from test_tables import make_analytic

    t = ErrorTable(*make_analytic())
    return {m: t for m in inst.supported_methods}, "ANALYTIC test table for every method"


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", type=int, default=1000)
    ap.add_argument("--nights", type=int, default=182)
    ap.add_argument("--start", default="2027-02-01")
    ap.add_argument("--step-min", type=float, default=10.0)
    ap.add_argument("--chunk-size", type=int, default=32)
    ap.add_argument("--naive-nights", type=int, default=4,
                    help="nights of the naive loop actually timed (scaled to --nights)")
    ap.add_argument("--workers", type=int, default=1, help="local worker processes")
    ap.add_argument("--skip-naive", action="store_true")
    ap.add_argument("--profile", action="store_true")
    args = ap.parse_args(argv)

    import astropy.units as u

    from skyaware_sched.feasibility import assess_feasibility
    from skyaware_sched.forecast import forecast_exposures, night_slots

    tg = synthetic_targets(args.targets)
    tables, label = tables_for("neid-hr")
    d0 = date.fromisoformat(args.start)
    d1 = d0 + timedelta(days=args.nights - 1)
    print(f"{args.targets} targets x {args.nights} nights ({d0}..{d1}) at kpno, "
          f"{args.step_min:g}-min slots, neid-hr methods {', '.join(tables)}; tables: {label}")
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at start")

    if args.profile:
        import cProfile
        import pstats
        prof = cProfile.Profile()
        prof.enable()
    import resource

    def cpu_s():
        me = resource.getrusage(resource.RUSAGE_SELF)
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime

    c0 = cpu_s()
    t0 = time.perf_counter()
    res = assess_feasibility(tg, "kpno", instrument="neid-hr", start=d0, end=d1,
                             tables=tables, step=args.step_min * u.min,
                             chunk_size=args.chunk_size, max_plots=0, workers=args.workers)
    t_feas = time.perf_counter() - t0
    c_feas = cpu_s() - c0
    if args.profile:
        prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(30)
    p = res.program
    print(f"feasibility: {t_feas:.1f} s wall, {c_feas:.1f} s CPU  "
          f"({p['target_slots_total']:,} target-slots, "
          f"{p['target_slots_evaluated']:,} forecast after the altitude cut, "
          f"{len(tables)} methods, {args.workers} worker process(es))")

    rss = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
              resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss) / 1024.0
    print(f"peak resident memory of a process: {rss:.0f} MB (chunks of {args.chunk_size} "
          "targets)")
    if args.skip_naive:
        return 0
    k = min(args.naive_nights, args.nights)
    nights = [d0 + timedelta(days=int(i)) for i in np.linspace(0, args.nights - 1, k)]
    c0 = cpu_s()
    t0 = time.perf_counter()
    for night in nights:
        slots = night_slots(night, "kpno", step=args.step_min * u.min)
        for m, t in tables.items():
            forecast_exposures(tg, slots, "kpno", instrument="neid-hr", method=m, table=t)
    t_naive_sub = time.perf_counter() - t0
    c_naive_sub = cpu_s() - c0
    t_naive = t_naive_sub * args.nights / k
    c_naive = c_naive_sub * args.nights / k
    print(f"naive per-night loop: {t_naive_sub:.1f} s wall, {c_naive_sub:.1f} s CPU for {k} "
          f"nights (all targets, every method), scaled x{args.nights / k:.1f} -> "
          f"{t_naive:.0f} s wall, {c_naive:.0f} s CPU for {args.nights} nights (ESTIMATE)")
    print(f"ratio naive / feasibility: {t_naive / t_feas:.1f}x wall, {c_naive / c_feas:.1f}x CPU")
    print(f"load average {os.getloadavg()[0]:.1f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
