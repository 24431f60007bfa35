"""Lookup speed of the error tables, beside scipy's RegularGridInterpolator (baseline).

    python bench/bench_tables.py [--instrument neid-hr --method none] [--n 1000000]

Uses the packaged table when it exists, else a synthetic table of the shipped grid shape
(V 0-16 x sky 14-24 x dv -60..60, 0.25 km/s within |dv| < 15). The baseline interpolates
the same stored fields (linear, float64 as scipy requires) and applies the same flux laws.
The first lookup of the process (numba loading the compiled kernel from its cache, or
compiling it) is timed on its own line and left out of the rates.
"""
from __future__ import annotations

import argparse
import time

import numpy as np


def synthetic_table():
    from skyaware_sched.tables import ErrorTable
    from skyaware_sched.tables.build import assemble_table

    vmag = np.arange(0, 16.01, 1.0)
    sky = np.arange(14, 24.01, 1.0)
    dv = np.concatenate([-np.arange(60, 15, -1.0), np.arange(-15, 15.01, 0.25),
                         np.arange(16, 60.01, 1.0)])
    V, S, D = np.meshgrid(vmag, sky, dv, indexing="ij")
    r = 10 ** (-0.4 * (S - V))
    bias = r * D * np.exp(-D ** 2 / (4 * 2.8 ** 2)) * 700
    var_sky = 4e-6 * 10 ** (-0.4 * S) * 10 ** (0.8 * V)
    var_read = 1e-9 * 10 ** (0.8 * V)
    floor = np.sqrt(2.5e-3 * 10 ** (0.4 * vmag) + 4e-8 * 10 ** (0.8 * vmag))
    arrays, meta = assemble_table(
        instrument="synthetic", method="none", vmag=vmag, sky_sb=sky, dv_kms=dv, bias_ms=bias,
        variances_ms2={"var_sky_photon_ms2": var_sky, "var_correction_read_ms2": var_read},
        floor_ms=floor, exptime_s=1200.0, simulator={}, engine="analytic-test", seed=0,
        realizations=0, source="analytic-test (benchmark only)")
    return ErrorTable(arrays, meta)


def scipy_lookup(table, rgis, V, S, D):
    pts = np.stack([np.clip(V, table.vmag[0], table.vmag[-1]),
                    np.clip(S, table.sky_sb[0], table.sky_sb[-1]),
                    np.clip(D, table.dv_kms[0], table.dv_kms[-1])], axis=1)
    var = {"sigma": np.zeros(V.size), "correction_noise": np.zeros(V.size)}
    bias = None
    for name, rgi in rgis.items():
        f = table.fields[name]
        scale = 10 ** (-0.4 * (f["star_flux_power"] * V + f["sky_flux_power"] * S))
        val = rgi(pts)
        mode = f.get("interpolation", "linear")
        power = {"linear": 1, "log_vmag_sky": 1, "sqrt_dv_log_vmag_sky": 2}[mode]
        val = val ** power * scale
        if name == "bias_norm":
            bias = np.where(np.abs(D) > table.dv_kms[-1], 0.0, val)
        else:
            var[f["part"]] += val
    sigma = np.sqrt(var["sigma"])
    correction = np.sqrt(var["correction_noise"])
    return bias, sigma, np.abs(bias) + sigma, correction


def best_of(fn, repeat):
    """Best wall time and best CPU time (the CPU time is robust to a shared, busy machine;
    numpy runs these loops on one core, so on an idle machine both agree)."""
    best, best_cpu = np.inf, np.inf
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    return best, best_cpu


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instrument", default="neid-hr")
    ap.add_argument("--method", default="none")
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    from scipy.interpolate import RegularGridInterpolator

    from skyaware_sched.tables import available_tables, kernel, load_table

    if (args.instrument, args.method) in available_tables():
        table = load_table(args.instrument, args.method)
        label = f"packaged {args.instrument}/{args.method}"
    else:
        table = synthetic_table()
        label = "synthetic table of the shipped grid shape (no packaged table found)"
    rng = np.random.default_rng(0)
    n = args.n
    V = rng.uniform(0, 16, n)
    S = rng.uniform(14, 24, n)
    D = rng.uniform(-60, 60, n)
    # the first call loads the compiled kernel from numba's cache or compiles it
    t_first = time.perf_counter()
    table.lookup(V[:1000], S[:1000], D[:1000])
    t_first = time.perf_counter() - t_first
    first_how = ("loaded from numba's cache" if kernel.interpolate.stats.cache_hits
                 else "compiled (no cache yet)")
    t_ours, c_ours = best_of(lambda: table.lookup(V, S, D), args.repeat)
    t_exp, c_exp = best_of(lambda: table.lookup(V, S, D, exptime_s=900.0), args.repeat)
    rgis = {name: RegularGridInterpolator((table.vmag, table.sky_sb, table.dv_kms),
                                          table.arrays[name].astype(np.float64))
            for name in table.fields}
    t_scipy, c_scipy = best_of(lambda: scipy_lookup(table, rgis, V, S, D),
                               max(1, args.repeat // 2))
    ours = table.lookup(V, S, D)
    ref_bias, ref_sigma, _, ref_corr = scipy_lookup(table, rgis, V, S, D)
    scale = np.nanmax(np.abs(ref_bias))
    rel_b = np.nanmax(np.abs(ours.bias_ms - ref_bias)) / (scale if scale > 0 else 1.0)
    rel_s = np.nanmedian(np.abs(ours.sigma_ms / ref_sigma - 1))
    has_corr = bool(np.any(ref_corr > 0))
    with np.errstate(invalid="ignore", divide="ignore"):
        rel_c = np.nanmedian(np.abs(ours.correction_noise_ms / ref_corr - 1)) if has_corr \
            else 0.0
    shape = "x".join(str(s) for s in table.shape)
    print(f"table: {label}, grid {shape}, fields {list(table.fields)}")
    print(f"query: {n} random points (V 0-16, sky 14-24, dv -60..60 km/s)")
    import os
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; best of "
          f"{args.repeat}: wall time, and CPU time of this process")
    for label_, (t, c) in (("skyaware lookup", (t_ours, c_ours)),
                           ("  with exptime_s", (t_exp, c_exp)),
                           ("scipy RGI (baseline)", (t_scipy, c_scipy))):
        print(f"{label_:<22}: wall {t * 1e3:7.1f} ms {n / t / 1e6:6.2f} M/s | "
              f"cpu {c * 1e3:7.1f} ms {n / c / 1e6:6.2f} M/s")
    print(f"first call            : {t_first:7.2f} s wall, kernel {first_how} (not in the "
          f"rates above)")
    print(f"speed-up over scipy   : {t_scipy / t_ours:6.1f} x (wall), "
          f"{c_scipy / c_ours:6.1f} x (cpu)")
    print(f"bias vs scipy (same trilinear scheme): max difference {rel_b:.1e} of the largest "
          f"bias (float32 vs float64)" if scale > 0 else
          f"bias vs scipy: max difference {rel_b:.1e} m/s (a bias-free table)")
    print(f"sigma vs scipy: median relative difference {rel_s:.1e} (scipy interpolates the "
          f"stored variance fields trilinearly, the table in log across V and sky)")
    print("correction noise vs scipy: " + (f"median relative difference {rel_c:.1e}"
                                           if has_corr else "none in this table (0 in both)"))


if __name__ == "__main__":
    main()
