"""How often a Moon-distance rule alone lets an exposure over the contamination budget.

    python docs/figures/moon_rule_scan.py [--year 2027] [--budgets 10,3] [--step-min 10]

For every night of the year at Kitt Peak whose Moon is 55-98% lit (mean over the night),
the NEID HR forecast of the bundled demo list on a grid of 10-min exposure starts: the
observable (target, start) pairs that keep the usual 30 deg from the Moon yet are predicted
over each budget (|bias| + sigma per exposure, uncorrected). Prints one line per night with
any, and the totals (docs/nightly.md quotes them).
"""
from __future__ import annotations

import argparse
from datetime import date, timedelta

import astropy.units as u
import numpy as np

MOON_RULE_DEG = 30.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--year", type=int, default=2027)
    ap.add_argument("--budgets", default="10,3", help="cm/s, comma separated")
    ap.add_argument("--step-min", type=float, default=10.0)
    args = ap.parse_args(argv)
    from skyaware_sched.forecast import forecast_exposures, night_slots
    from skyaware_sched.targets import demo_targets

    budgets = [float(b) for b in args.budgets.split(",")]
    targets = demo_targets()
    nights, totals = 0, {b: [0, 0, 0] for b in budgets}   # slots over, nights with, slots
    day = date(args.year, 1, 1)
    while day.year == args.year:
        night = day.isoformat()
        day += timedelta(days=1)
        starts = night_slots(night, "kpno", step=args.step_min * u.min)
        fc = forecast_exposures(targets, starts, "kpno", instrument="neid-hr",
                                budget=budgets[0] * u.cm / u.s)
        illum = float(np.mean(fc.moon_illumination))
        if not 0.55 <= illum <= 0.98:
            continue
        nights += 1
        allowed = np.asarray(fc.observable) & (np.asarray(fc.moon_sep_deg) > MOON_RULE_DEG)
        total_cm = np.asarray(fc.total_ms) * 100.0
        over = {b: int(np.sum(allowed & (total_cm > b))) for b in budgets}
        for b, n in over.items():
            totals[b][0] += n
            totals[b][1] += n > 0
            totals[b][2] += int(allowed.sum())
        if any(over.values()):
            print(f"{night}  Moon {100 * illum:3.0f}%  {int(allowed.sum()):4d} slots with the "
                  f"Moon > {MOON_RULE_DEG:g} deg:  "
                  + ", ".join(f"{n:4d} over {b:g} cm/s" for b, n in over.items()))
    print(f"\n{nights} nights of {args.year} with the Moon 55-98% lit, demo list, NEID HR, "
          f"{args.step_min:g}-min starts, Moon > {MOON_RULE_DEG:g} deg:")
    for b, (over, with_any, slots) in totals.items():
        print(f"  budget {b:g} cm/s: {over} of {slots} observable slots over it, "
              f"on {with_any} night(s)")


if __name__ == "__main__":
    main()
