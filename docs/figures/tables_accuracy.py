"""Interpolation accuracy of the packaged tables against direct simulator calls.

    python docs/figures/tables_accuracy.py [--instrument neid-hr] [--method M ...]

Queries every table half-way between its nodes (V and sky +0.25 mag on the 0.5-mag grid,
dv between dv nodes) and compares with ``simulate_grid`` at the same points (same engine and
reference conditions). Errors: |bias| error relative to the worst case over dv of |bias| +
sigma at that (V, sky); sigma and floor relative errors. By regime of sky - V (mag).
The numbers quoted in docs/tables.md come from this script.
"""
from __future__ import annotations

import argparse
import warnings

import numpy as np


def check(table, regimes=((2.0, np.inf), (0.0, 2.0))):
    from skyaware_sched.simulate import simulate_grid

    dv_nodes = table.dv_kms
    mid = 0.5 * (dv_nodes[1:] + dv_nodes[:-1])
    dvq = np.concatenate([mid[np.abs(mid) < 15][::3], mid[np.abs(mid) >= 15][::4]])
    hv = 0.5 * (table.vmag[1] - table.vmag[0])
    hs = 0.5 * (table.sky_sb[1] - table.sky_sb[0])
    Vq = table.vmag[:-1] + hv
    Sq = table.sky_sb[:-1] + hs
    g = simulate_grid(table.instrument, table.method, Vq, Sq, dvq,
                      engine=table.metadata["engine"])
    r = table.lookup(Vq[:, None, None], Sq[None, :, None], dvq[None, None, :])
    tot = np.abs(g.bias_ms) + g.sigma_ms
    worst = np.nanmax(tot, axis=2, keepdims=True)
    eb = np.abs(r.bias_ms - g.bias_ms) / worst
    es = np.abs(r.sigma_ms / g.sigma_ms - 1)
    ef = np.abs(r.floor_ms / g.floor_ms - 1)
    contrast = (Sq[None, :] - Vq[:, None])[..., None] * np.ones_like(eb)
    out = {}
    for lo, hi in regimes:
        sel = (contrast >= lo) & (contrast < hi) & np.isfinite(eb) & np.isfinite(es)
        out[(lo, hi)] = (float(np.max(eb[sel])), float(np.max(es[sel])),
                         float(np.max(ef[sel])), int(sel.sum()))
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
        for (lo, hi), (eb, es, ef, n) in res.items():
            print(f"{args.instrument}/{m:<18} sky-V in [{lo:g}, {hi:g}) mag: max |bias err| "
                  f"{eb * 100:.3f}% of worst, sigma {es * 100:.3f}%, floor {ef * 100:.4f}% "
                  f"({n} points)")


if __name__ == "__main__":
    main()
