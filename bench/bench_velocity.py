"""Benchmark: velocities for 1000 targets x 1000 times, against per-target loops.

    python bench/bench_velocity.py [--targets 1000] [--times 1000] [--subset 20]

Prints the vectorised wall time of ``barycentric_correction`` and ``velocity_separation``
(moon, sun, zodiacal) on the full grid, and the ratio against (a) a loop over targets, one
call per target vectorised over the times, and (b) a fully scalar loop, one call per
(target, time). The loops are timed on ``--subset`` targets (and subset pairs) and SCALED
linearly to the full grid (the printout says so).
"""
from __future__ import annotations

import argparse
import time as _time

import astropy.units as u
import numpy as np
from astropy.time import Time

from skyaware_sched import velocity as V
from skyaware_sched.sites import load_site
from skyaware_sched.targets import demo_targets


def timed(fn, *a, **k):
    t0 = _time.perf_counter()
    out = fn(*a, **k)
    return _time.perf_counter() - t0, out


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", type=int, default=1000)
    ap.add_argument("--times", type=int, default=1000)
    ap.add_argument("--subset", type=int, default=20)
    args = ap.parse_args(argv)
    import warnings

    warnings.simplefilter("ignore")  # IERS polar-motion extrapolation warnings for 2027
    demo = demo_targets()
    targets = demo[np.arange(args.targets) % len(demo)]
    times = Time("2027-01-01T00:00") + np.linspace(0, 365, args.times) * u.day
    loc = load_site("kpno").location
    V.barycentric_correction(targets[:2], times[:2], loc)  # warm-up (tables, ERFA)
    grid = f"{args.targets} targets x {args.times} times"
    print(f"velocity benchmark, {grid}, site kpno, demo stars repeated")
    t_bc, bc = timed(V.barycentric_correction, targets, times, loc)
    print(f"barycentric_correction (vectorised):           {t_bc:7.2f} s  shape {bc.shape}")
    t_dvs = {}
    for source in ("moon", "sun", "zodiacal"):
        t_dvs[source], dv = timed(V.velocity_separation, targets, times, loc, source)
        print(f"velocity_separation {source:<9} (vectorised):    {t_dvs[source]:7.2f} s")
    t_rg, _ = timed(V.velocity_separation_range, targets, times, loc, "moon")
    print(f"velocity_separation_range moon (vectorised):   {t_rg:7.2f} s")

    n_sub = min(args.subset, args.targets)
    t0 = _time.perf_counter()
    for i in range(n_sub):
        V.barycentric_correction(targets[i], times, loc)
    per_target = (_time.perf_counter() - t0) / n_sub * args.targets
    print(f"barycentric_correction per-target loop (each call vectorised over times), "
          f"timed on {n_sub} targets, "
          f"scaled x{args.targets / n_sub:g}: {per_target:7.1f} s -> ratio "
          f"{per_target / t_bc:6.1f}x")
    t0 = _time.perf_counter()
    for i in range(n_sub):
        V.velocity_separation(targets[i], times, loc, "moon")
    per_target_dv = (_time.perf_counter() - t0) / n_sub * args.targets
    print(f"velocity_separation moon per-target loop, timed on {n_sub} targets, scaled "
          f"x{args.targets / n_sub:g}: {per_target_dv:7.1f} s -> ratio "
          f"{per_target_dv / t_dvs['moon']:6.1f}x")
    t0 = _time.perf_counter()
    for i in range(n_sub):
        V.barycentric_correction(targets[i], times[i], loc)
    scalar = (_time.perf_counter() - t0) / n_sub * args.targets * args.times
    print(f"barycentric_correction scalar loop (one call per target-time), timed on "
          f"{n_sub} pairs, scaled "
          f"x{args.targets * args.times / n_sub:g}: {scalar:9.0f} s -> ratio "
          f"{scalar / t_bc:8.0f}x")


if __name__ == "__main__":
    main()
