"""Benchmark of the night-queue optimiser (prints figures; not part of the test suite).

200 targets drawn at random (seeded) over the sky visible from Kitt Peak on the night that
begins 2027-03-15 (local), 1-minute slots over the dark time (Sun below -12 deg), real
altitude windows from astropy (altitude >= 30 deg, airmass <= 2, Moon separation >= 30 deg),
TTP-like requests (priority 1-10, exposures of 5-20 min, 1-2 exposures a visit, 1-2 visits
2 h apart) and a SYNTHETIC contamination field (skyaware_sched.queue.testing; not a
prediction) against the 0.10 m/s per-exposure budget.

Scenarios: fixed 180 s acquisition per visit (CP-SAT 30 s), and sequence-dependent slews
(WIYN-like: 1 deg/s per axis + 120 s settle; CP-SAT pairwise 30 s and 120 s, AddCircuit
30 s), each beside the greedy
baselines and astroplan's PriorityScheduler on the same problem. Gaps are against CP-SAT's
own proven bound and against the independent LP bound (bound.py, full resolution).

    python bench/bench_queue.py            # ~6 min on 2 cores
    python bench/bench_queue.py --quick    # 10 s limits, no time-indexed run
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

import skyaware_sched  # noqa: F401  (offline astropy)
from skyaware_sched.queue import (Overheads, check_result, lp_bound, solve_astroplan,
                                  solve_cpsat, solve_greedy)
from skyaware_sched.queue import testing
from skyaware_sched.sites import load_site


def build(n, seed, night, overheads, contamination_scale):
    coords = testing.visible_random_sky(n, seed, local_date=night)
    rng = np.random.default_rng(seed)
    priority = rng.integers(1, 11, n).astype(float)
    exptime = rng.choice([300.0, 600.0, 900.0, 1200.0], n)
    n_exp = rng.integers(1, 3, n)
    visits = rng.choice([1, 1, 2], n)
    original = testing.synthetic_contamination

    def scaled(geo, seed=0):
        return original(geo, seed, scale_ms=contamination_scale)

    testing.synthetic_contamination = scaled
    try:
        problem, _ = testing.real_night_problem(
            coords, [f"R{i:03d}" for i in range(n)], local_date=night, priority=priority,
            exptime_s=exptime, exposures_per_visit=n_exp, visits=visits, min_spacing_h=2.0,
            overheads=overheads, contamination_seed=seed)
    finally:
        testing.synthetic_contamination = original
    return problem


def row(name, result, lp):
    m, r = result.metrics, result.solver
    violations = len(check_result(result))
    bound = r.science_bound
    gap = (bound - r.science) / bound if np.isfinite(bound) and bound > 0 else float("nan")
    return {"method": name, "status": r.status.split(" ")[0], "visits": m["visits"],
            "exposures": m["exposures"], "priority_sum": m["priority_sum"],
            "bound": bound, "gap_bound": gap,
            "gap_lp": (lp - r.science) / lp if lp > 0 else float("nan"),
            "over_budget": m["over_budget_exposures"], "violations": violations,
            "night_used": m["night_fraction_used"],
            "phase1_s": r.details.get("phase1_s", float("nan")), "wall_s": r.wall_s}


def show(title, rows):
    print(f"\n### {title}\n")
    cols = ["method", "status", "visits", "exposures", "priority_sum", "bound", "gap_bound",
            "gap_lp", "over_budget", "violations", "night_used", "phase1_s", "wall_s"]
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for r in rows:
        cells = []
        for c in cols:
            v = r[c]
            if isinstance(v, float):
                if c in ("gap_bound", "gap_lp", "night_used"):
                    cells.append("-" if not np.isfinite(v) else f"{100 * v:.2f}%")
                elif c in ("wall_s", "phase1_s"):
                    cells.append("-" if not np.isfinite(v) else f"{v:.1f}")
                else:
                    cells.append("-" if not np.isfinite(v) else f"{v:g}")
            else:
                cells.append(str(v))
        print("| " + " | ".join(cells) + " |")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", type=int, default=200)
    ap.add_argument("--seed", type=int, default=2027)
    ap.add_argument("--night", default="2027-03-15")
    ap.add_argument("--contamination-scale", type=float, default=0.03,
                    help="scale of the synthetic contamination field, m/s")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    short = 10.0 if args.quick else 30.0
    long = 20.0 if args.quick else 120.0
    t_start = time.perf_counter()
    print(f"cores: {os.cpu_count()}, load average at start: {os.getloadavg()}")
    observer = load_site("kpno").observer()

    fixed = build(args.targets, args.seed, args.night, Overheads.fixed(180.0),
                  args.contamination_scale)
    up = fixed.visit_start_ok(budget=False).any(axis=1)
    ok = fixed.visit_start_ok(budget=True).any(axis=1)
    print(f"night {args.night}: {fixed.start.isot} + {fixed.n_slots} min; {args.targets} "
          f"targets, {int(up.sum())} observable for a whole visit, {int(ok.sum())} of them "
          f"under budget somewhere; {int(fixed.visits.sum())} visits requested")

    lp = lp_bound(fixed)
    print(f"LP bound (fixed overhead, full resolution): {lp['bound']:.2f} in {lp['wall_s']:.1f} s")
    rows = [row(f"CP-SAT compact {short:g} s", solve_cpsat(fixed, time_limit_s=short,
                                                           num_workers=args.workers), lp["bound"])]
    if not args.quick:
        rows.append(row(f"CP-SAT default portfolio {short:g} s",
                        solve_cpsat(fixed, time_limit_s=short, num_workers=args.workers,
                                    subsolvers=None), lp["bound"]))
        rows.append(row(f"CP-SAT time-indexed {short:g} s",
                        solve_cpsat(fixed, time_limit_s=short, num_workers=args.workers,
                                    formulation="time-indexed"), lp["bound"]))
    rows.append(row("greedy priority-first", solve_greedy(fixed), lp["bound"]))
    rows.append(row("greedy dispatch", solve_greedy(fixed, rule="dispatch"), lp["bound"]))
    rows.append(row("astroplan PriorityScheduler", solve_astroplan(fixed, observer),
                    lp["bound"]))
    show("Fixed overhead (180 s acquisition per visit)", rows)

    slews = build(args.targets, args.seed, args.night, Overheads.wiyn_like(),
                  args.contamination_scale)
    lp2 = lp_bound(slews)
    print(f"\nLP bound (slews relaxed to the least transition into each target): "
          f"{lp2['bound']:.2f} in {lp2['wall_s']:.1f} s")
    rows = []
    for limit, formulation in ((short, "pairwise"), (long, "pairwise"), (short, "circuit")):
        result = solve_cpsat(slews, time_limit_s=limit, num_workers=args.workers,
                             slews=formulation)
        d = result.solver.details
        rows.append(row(f"CP-SAT {d.get('slew_formulation')} {limit:g} s", result, lp2["bound"]))
        print(f"  {formulation} {limit:g} s: warm start (fixed "
              f"{d.get('warm_start_acquisition_s', 0):g} s acquisition) priority sum "
              f"{d.get('warm_start_priority_sum')}, {d.get('slew_pairs')} pairs, "
              f"{d.get('arcs')} arcs")
    rows.append(row("greedy priority-first", solve_greedy(slews), lp2["bound"]))
    rows.append(row("greedy dispatch", solve_greedy(slews, rule="dispatch"), lp2["bound"]))
    rows.append(row("astroplan PriorityScheduler", solve_astroplan(slews, observer),
                    lp2["bound"]))
    show("Sequence-dependent slews (1 deg/s per axis, 120 s settle)", rows)
    print(f"\ntotal {time.perf_counter() - t_start:.0f} s; load average at end: "
          f"{os.getloadavg()}")
    print("columns: bound = CP-SAT's proven bound on the priority sum; gap_bound, gap_lp = "
          "(bound - priority_sum) / bound for CP-SAT's bound and the LP bound; over_budget = "
          "exposures predicted over 0.10 m/s (synthetic field); violations = independent "
          "checker findings (budget, windows, overheads, spacing); night_used = shutter-open "
          "fraction of the dark time; phase1_s = when CP-SAT's phase 1 (priority sum) ended, "
          "proven or at its share of the limit; wall_s includes the tie-break phase.")


if __name__ == "__main__":
    main()
