"""Interpolation accuracy of the packaged tables against direct simulator calls.

    python docs/figures/tables_accuracy.py [--instrument neid-hr] [--method M ...]

Queries every table half-way between its nodes (V and sky +0.25 mag on the 0.5-mag grid,
dv between dv nodes) and compares with ``simulate_grid`` at the same points (same engine and
reference conditions). Errors: bias and sigma errors relative to the worst case over dv of
|bias| + sigma at that (V, sky); sigma relative to itself; the correction noise relative
to its worst case over dv; floor. By regime of sky - V (mag);
points with the sky brighter than the star are not simulated.
The numbers quoted in docs/tables.md come from this script.
"""
from __future__ import annotations

import argparse
import warnings

import numpy as np


#: regimes of sky - V (mag) the errors are reported by (docs/tables.md "Accuracy"): beyond
#: 6 mag the contamination error is below ~18 m/s at any V, the regime of every decision
REGIMES = ((6.0, np.inf), (5.0, 6.0), (2.0, 5.0), (0.0, 2.0))


def check(table, regimes=REGIMES):
    from skyaware_sched.simulate import simulate_grid

    dv_nodes = table.dv_kms
    mid = 0.5 * (dv_nodes[1:] + dv_nodes[:-1])
    dvq = np.concatenate([mid[np.abs(mid) < 15][::3], mid[np.abs(mid) >= 15][::4]])
    hv = 0.5 * (table.vmag[1] - table.vmag[0])
    hs = 0.5 * (table.sky_sb[1] - table.sky_sb[0])
    Vq = table.vmag[:-1] + hv
    Sq = table.sky_sb[:-1] + hs
    shape = (Vq.size, Sq.size, dvq.size)
    bias, sigma, corr, floor = (np.full(shape, np.nan) for _ in range(4))
    for i, v in enumerate(Vq):   # the simulator is not asked where the sky outshines the star
        ok = np.flatnonzero(Sq - v >= 0)
        if ok.size == 0:
            continue
        try:
            g = simulate_grid(table.instrument, table.method, [v], Sq[ok], dvq,
                              engine=table.metadata["engine"])
        except np.linalg.LinAlgError:
            continue
        bias[i, ok], sigma[i, ok], floor[i, ok] = g.bias_ms[0], g.sigma_ms[0], g.floor_ms[0]
        corr[i, ok] = g.correction_noise_ms[0]
    r = table.lookup(Vq[:, None, None], Sq[None, :, None], dvq[None, None, :])
    tot = np.abs(bias) + sigma
    worst = np.nanmax(tot, axis=2, keepdims=True)
    eb = np.abs(r.bias_ms - bias) / worst
    es = np.abs(r.sigma_ms / sigma - 1)
    esw = np.abs(r.sigma_ms - sigma) / worst
    ef = np.abs(r.floor_ms / floor - 1)
    # the correction noise relative to its largest value over dv at that (V, sky): it
    # passes through 0 where the subtracted model's CCF stops moving the fit (dv = 0 and
    # the bias's other zeros), a kink between dv nodes that linear interpolation rounds off
    corr_worst = np.nanmax(corr, axis=2, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        ec = np.where(corr_worst > 0, np.abs(r.correction_noise_ms - corr) / corr_worst, 0.0)
    contrast = (Sq[None, :] - Vq[:, None])[..., None] * np.ones_like(eb)
    out = {}
    for lo, hi in regimes:
        sel = (contrast >= lo) & (contrast < hi) & np.isfinite(eb) & np.isfinite(es)
        out[(lo, hi)] = (float(np.max(eb[sel])), float(np.max(esw[sel])),
                         float(np.max(es[sel])), float(np.max(ef[sel])),
                         float(np.nanmax(ec[sel])), int(sel.sum()))
    return out, dvq.size


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instrument", default="neid-hr")
    ap.add_argument("--method", action="append")
    args = ap.parse_args(argv)
    from skyaware_sched.tables import available_tables, load_table

    warnings.simplefilter("ignore", RuntimeWarning)
    methods = args.method or [m for i, m in available_tables() if i == args.instrument]
    for m in methods:
        table = load_table(args.instrument, m)
        res, n_dv = check(table)
        for (lo, hi), (eb, esw, es, ef, ec, n) in res.items():
            print(f"{args.instrument}/{m:<18} sky-V in [{lo:g}, {hi:g}) mag: max error of "
                  f"bias {eb * 100:.3f}% and sigma {esw * 100:.3f}% of the worst case; "
                  f"sigma {es * 100:.3f}% of itself; correction noise {ec * 100:.3f}% of "
                  f"its worst case over dv; floor {ef * 100:.4f}% ({n} points)")


if __name__ == "__main__":
    main()
