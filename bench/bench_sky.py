"""Benchmark: the vectorised sky model on 1000 targets x 1000 times against the naive way.

    python bench/bench_sky.py [--targets 1000] [--times 1000] [--naive-targets 5]

Vectorised: ``SkyModel.brightness`` (Sun and Moon once per time, all targets' alt/az in one
numpy product, all formulas on (n_targets, n_times) arrays).
Naive: one astropy ``AltAz`` transform per target (over all times; the Sun and Moon once),
then a scalar Python formula per (target, time) point. The naive way is timed on
``--naive-targets`` targets and scaled linearly to the full target count (it is linear in
the number of targets); the script says so in its output. Results agree to a few 1e-3 mag:
the naive way takes the Moon from astropy's builtin lunar series, which differs from the
package's ERFA moon98 by up to 20 arcsec (it matters only close to the Moon and in the
horizon taper at moonrise/moonset; with the same Moon the two agree to 7e-7 mag).
"""
from __future__ import annotations

import argparse
import math
import time

import astropy.units as u
import numpy as np
from astropy.coordinates import AltAz, SkyCoord, get_body
from astropy.time import Time

from skyaware_sched.sky import SkyModel
from skyaware_sched.sky.zodiacal import ecliptic_lon_lat_deg, zodiacal_sb_above_atmosphere


def _scalar_point(model, alt, az, sun_alt, sun_az, moon_alt, moon_az, phase, dist,
                  lon, lat, sun_lon):
    """One (target, time) point with scalar math (the same formulas as the package)."""
    k = model.extinction
    z = min(90.0 - alt, 90.0)
    zm = min(90.0 - moon_alt, 90.0)

    def X(zd):
        return 1.0 / math.sqrt(1.0 - 0.96 * math.sin(math.radians(zd)) ** 2)

    ra, rm = math.radians, math.radians
    cos_rho = (math.sin(ra(alt)) * math.sin(rm(moon_alt))
               + math.cos(ra(alt)) * math.cos(rm(moon_alt)) * math.cos(ra(az - moon_az)))
    rho = math.degrees(math.acos(max(-1.0, min(1.0, cos_rho))))
    a = abs(phase)
    istar = 10 ** (-0.4 * (3.84 + 0.026 * a + 4e-9 * a ** 4))
    if a < 7.0:
        istar *= 1.35 - 0.05 * a
    istar *= (384_400.0 / dist) ** 2
    mie = 10 ** (6.15 - rho / 40.0)
    if rho <= 10.0:
        mie = max(mie, 6.2e7 / max(rho, 0.25) ** 2)
    f = 10 ** 5.36 * (1.06 + math.cos(math.radians(rho)) ** 2) + mie
    s = min(max((moon_alt + 1.0) / 2.0, 0.0), 1.0)
    moon = f * istar * 10 ** (-0.4 * k * X(zm)) * (1 - 10 ** (-0.4 * k * X(z))) * s * s * (3 - 2 * s)
    xx = X(z)
    dark = (model.dark.airglow_nl + model.dark.light_pollution_nl) * 10 ** (-0.4 * k * (xx - 1)) * xx
    cz = math.cos(math.radians(z))
    zodi_top = 34.08 * math.exp(20.7233 - 0.92104 * float(
        zodiacal_sb_above_atmosphere(lon - sun_lon, lat)))
    zodi = zodi_top * 10 ** (-0.4 * k / (cz + 0.025 * math.exp(-11 * cz)))
    twi = 0.0
    if sun_alt > -18.0:
        h = min(sun_alt, 0.0)
        x = min(-h - 5.0, 13.0)
        mu = 11.84 + 1.518 * x - 0.057 * x * x if x >= 0 else 11.84 + 1.518 * x
        night = 11.84 + 1.518 * 13 - 0.057 * 169
        zen = 34.08 * (math.exp(20.7233 - 0.92104 * mu) - math.exp(20.7233 - 0.92104 * night))
        am = 1.0 / (cz + 0.50572 * (96.07995 - z) ** -1.6364)
        xm = min(max(am, 1.0), 3.0) - 1.0
        cd = max(math.cos(math.radians(az - sun_az)), 0.0)
        twi = max(zen, 0.0) * 10 ** (0.2977 * xm + 0.3164 * cd * xm)
    total = moon + dark + zodi + twi
    return (20.7233 - math.log(total / 34.08)) / 0.92104


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--targets", type=int, default=1000)
    ap.add_argument("--times", type=int, default=1000)
    ap.add_argument("--naive-targets", type=int, default=5)
    args = ap.parse_args()

    rng = np.random.default_rng(0)
    n, m = args.targets, args.times
    coords = SkyCoord(rng.uniform(0, 360, n) * u.deg,
                      np.degrees(np.arcsin(rng.uniform(-1, 1, n))) * u.deg)
    times = Time("2027-03-17T01:00") + np.linspace(0, 12, m) * u.hour
    model = SkyModel("kpno")
    model.brightness(coords[:2], times[:2])  # warm-up (imports, IERS table)

    t0 = time.perf_counter()
    sm = model.sun_moon(times)
    t1 = time.perf_counter()
    b = model.brightness(coords, sunmoon=sm)
    t2 = time.perf_counter()
    vec = t2 - t0
    print(f"vectorised: {n} targets x {m} times = {n * m:,} points in {vec:.2f} s "
          f"(Sun/Moon once per time {t1 - t0:.2f} s, all targets {t2 - t1:.2f} s)")

    k = args.naive_targets
    t3 = time.perf_counter()
    loc = model.site.location
    frame = AltAz(obstime=times, location=loc, pressure=0 * u.hPa)
    sun = get_body("sun", times, loc).transform_to(frame)
    moon = get_body("moon", times, loc).transform_to(frame)
    sun_lon = sm.sun_ecliptic_lon_deg  # (shared; cheap either way)
    lon, lat = ecliptic_lon_lat_deg(np.stack([
        np.cos(coords.dec.rad) * np.cos(coords.ra.rad),
        np.cos(coords.dec.rad) * np.sin(coords.ra.rad), np.sin(coords.dec.rad)], -1))
    t4 = time.perf_counter()
    naive = np.empty((k, m))
    sun_alt, sun_az = sun.alt.deg, sun.az.deg
    moon_alt, moon_az = moon.alt.deg, moon.az.deg
    phase, dist = sm.moon_phase_angle_deg, sm.moon_distance_km
    for i in range(k):
        aa = coords[i].transform_to(frame)  # one astropy transform per target
        alt, az = aa.alt.deg, aa.az.deg
        for j in range(m):  # one scalar formula per point
            naive[i, j] = _scalar_point(model, alt[j], az[j], sun_alt[j], sun_az[j],
                                        moon_alt[j], moon_az[j], phase[j], dist[j],
                                        lon[i], lat[i], sun_lon[j])
    t5 = time.perf_counter()
    per_target = (t5 - t4) / k
    naive_full = (t4 - t3) + per_target * n
    diff = np.max(np.abs(naive - b.total_sb[:k]))
    print(f"naive: astropy AltAz per target + scalar formula per point, timed on {k} targets "
          f"x {m} times ({t5 - t4:.2f} s, {per_target:.2f} s a target) and scaled linearly "
          f"to {n} targets: {naive_full:.0f} s")
    print(f"speed-up: {naive_full / vec:.0f}x; max |naive - vectorised| = {diff:.1e} mag")


if __name__ == "__main__":
    main()
