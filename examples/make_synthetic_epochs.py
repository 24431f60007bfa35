"""Make the synthetic epochs file of docs/audit.md: one star observed ~60 times over a year.

A V = 7 G dwarf ("SYN-1", RA 3h, Dec +30, systemic RV +21 km/s, so that its dv to the Moon crosses the danger band in the autumn) is observed with NEID
(neid-hr, no sky correction) from Kitt Peak on 60 random nights between 2027-07-01 and
2028-06-30, at a random time when it is above 40 deg during nautical night (so the Moon
has random phases and positions). The noise, 2 cm/s, is idealised (real EPRV noise
is 10-50 cm/s, which hides a few-cm/s bias epoch by epoch: the reason it must be
predicted), so that the figures show the injected bias and its removal. Its RVs are

    rv_ms = planet (K = 1 m/s, P = 37.3 d, circular) + N(0, rv_err_ms) + PREDICTED bias,

the bias predicted by :func:`skyaware_sched.audit.audit_epochs` for each exposure, so an
audit of the file recovers it: rv_corrected_ms = planet + noise. The file uses DACE-style
columns (rjd = BJD_TDB - 2400000 at mid-exposure, vrad, svrad in m/s, texp in s,
ins_name) plus the star's own ra, dec, vmag, rv_kms. BJD_TDB is computed forward from the
UTC mid-exposure with astropy's light_travel_time (the audit inverts it).

    python examples/make_synthetic_epochs.py [--table analytic|packaged|FILE.npz] [--seed 1]
        [--out examples/synthetic_epochs.csv]

``--table analytic`` (the default while no packaged table exists) uses the analytic
peak-pulling TEST table of tests/test_tables.py; the file header records which table made it.
"""
from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import astropy.units as u
import numpy as np
import pandas as pd
from astropy.coordinates import SkyCoord
from astropy.time import Time

REPO = Path(__file__).resolve().parents[1]
STAR = {"target": "SYN-1", "ra": 45.0, "dec": 30.0, "vmag": 7.0, "rv_kms": 21.0}
PLANET = {"K_ms": 1.0, "P_d": 37.3, "T0_rjd": 61600.0}
N_EPOCHS, EXPTIME_S, RV_ERR_MS = 60, 900.0, 0.02
SITE, INSTRUMENT = "kpno", "neid-hr"


def analytic_table():
    """The analytic peak-pulling test table of tests/test_tables.py (TEST DATA)."""
    sys.path.insert(0, str(REPO / "tests"))
    from test_tables import make_analytic

    from skyaware_sched.tables import ErrorTable

    return ErrorTable(*make_analytic())


def get_table(spec: str):
    from skyaware_sched.tables import ErrorTable, available_tables

    if spec == "auto":
        spec = "packaged" if (INSTRUMENT, "none") in available_tables() else "analytic"
    if spec == "analytic":
        return analytic_table(), "analytic peak-pulling test table (tests/test_tables.py)"
    if spec == "packaged":
        return None, f"packaged {INSTRUMENT}/none table"
    return ErrorTable.from_file(spec), f"table file {spec}"


def observing_times(rng: np.random.Generator) -> Time:
    """Mid-exposure UTC times: random nights, random moment with the star above 40 deg and
    the Sun below -12 deg (a 10-minute grid over the year, one ephemeris pass)."""
    from skyaware_sched.ephemeris import SunMoon
    from skyaware_sched.sites import load_site

    site = load_site(SITE)
    coord = SkyCoord(STAR["ra"] * u.deg, STAR["dec"] * u.deg)
    grid = Time("2027-07-01T12:00") + np.arange(0.0, 366 * 144) * 10 * u.min
    sm = SunMoon(grid, site.location)
    ok = (sm.target_altaz(coord).alt_deg[0] > 40.0) & (sm.sun_alt_deg < -12.0)
    night = np.floor(grid.jd + site.longitude_deg / 360.0)  # local solar date
    nights = np.unique(night[ok])
    chosen = np.sort(rng.choice(nights, size=N_EPOCHS, replace=False))
    mids = [grid[rng.choice(np.flatnonzero(ok & (night == n)))] for n in chosen]
    jd = np.array([m.jd for m in mids]) + rng.uniform(-5, 5, N_EPOCHS) / 1440.0
    return Time(jd, format="jd", scale="utc")


def make_epochs(seed: int = 1, table=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(epochs in the file's DACE-style columns, truth: mid UTC, bias, planet, noise)."""
    from skyaware_sched.audit import audit_epochs
    from skyaware_sched.sites import load_site

    rng = np.random.default_rng(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mids = observing_times(rng)
        plain = pd.DataFrame({"target": STAR["target"], "time": mids.isot,
                              "exptime_s": EXPTIME_S, "ra": STAR["ra"], "dec": STAR["dec"],
                              "vmag": STAR["vmag"], "rv_kms": STAR["rv_kms"]})
        pred = audit_epochs(plain, instrument=INSTRUMENT, method="none", table=table).epochs
        loc = load_site(SITE).location
        coord = SkyCoord(STAR["ra"] * u.deg, STAR["dec"] * u.deg)
        t = Time(mids.jd, format="jd", scale="utc", location=loc)
        bjd = t.tdb + t.light_travel_time(coord, kind="barycentric", location=loc)
    rjd = bjd.jd - 2400000.0
    planet = PLANET["K_ms"] * np.sin(2 * np.pi * (rjd - PLANET["T0_rjd"]) / PLANET["P_d"])
    noise = rng.normal(0.0, RV_ERR_MS, len(rjd))
    bias = pred["bias_ms"].to_numpy(float)
    epochs = pd.DataFrame({"target": STAR["target"], "rjd": np.round(rjd, 8),
                           "vrad": np.round(planet + noise + bias, 6), "svrad": RV_ERR_MS,
                           "texp": EXPTIME_S, "ins_name": "NEID", "ra": STAR["ra"],
                           "dec": STAR["dec"], "vmag": STAR["vmag"], "rv_kms": STAR["rv_kms"]})
    truth = pd.DataFrame({"mid_utc": mids.isot, "bias_ms": bias, "planet_ms": planet,
                          "noise_ms": noise, "flag": pred["flag"]})
    return epochs, truth


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--table", default="auto", help="analytic | packaged | FILE.npz "
                    "(default: packaged if it exists, else analytic)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=str(REPO / "examples" / "synthetic_epochs.csv"))
    args = ap.parse_args(argv)
    table, what = get_table(args.table)
    epochs, truth = make_epochs(args.seed, table)
    out = Path(args.out)
    header = (f"# Synthetic epochs made by examples/make_synthetic_epochs.py --seed {args.seed}\n"
              f"# star {STAR}; planet {PLANET}; noise N(0, {RV_ERR_MS} m/s)\n"
              f"# vrad = planet + noise + predicted contamination bias ({what}, "
              f"{INSTRUMENT}, method none, site {SITE})\n"
              "# columns DACE-style: rjd = BJD_TDB - 2400000 (mid-exposure), vrad/svrad m/s, "
              "texp s\n")
    tmp = out.with_suffix(".tmp")
    tmp.write_text(header + epochs.to_csv(index=False))
    tmp.replace(out)
    truth.to_csv(out.with_name(out.stem + "_truth.csv"), index=False, float_format="%.6g")
    print(f"wrote {out} ({len(epochs)} epochs; {what}); max |bias| "
          f"{np.nanmax(np.abs(truth['bias_ms'])):.3g} m/s; flags "
          f"{truth['flag'].value_counts().to_dict()}")


if __name__ == "__main__":
    main()
