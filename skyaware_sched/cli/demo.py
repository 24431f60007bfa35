"""``skyaware-sched demo``: the sky model through a bundled demo night (until the queue exists).

The night of 2027-03-16 (local, MST) at Kitt Peak: a waxing gibbous Moon (67-69% lit, full
on 2027-03-22) is up from the evening until ~03:20 local, so the night shows moonlit sky,
moonset and dark sky. Eight well-known bright RV stars observable in March.
"""
from __future__ import annotations

# name, HD, RA, Dec (deg, ICRS). Positions: Gaia DR3 at J2016.0 (Soubiran et al. 2023, Gaia
# Benchmark Stars v3) and, for 47 UMa, Hipparcos-2 (van Leeuwen 2007) at J1991.25, as listed
# in /work/shared/reference/rv_stars.csv (FACTS 9). Proper motion since the epoch (< 0.03 deg)
# is irrelevant to the sky brightness. The real demo target list lives in skyaware_sched.targets.
DEMO_STARS = [
    ("55 Cnc", "HD 75732", 133.14676062, 28.32978300),
    ("20 LMi", "HD 86728", 150.24996759, 31.92176198),
    ("47 UMa", "HD 95128", 164.86756566, 40.43012282),
    ("61 UMa", "HD 101501", 175.26250051, 34.19993958),
    ("bet Vir", "HD 102870", 177.67712092, 1.76351853),
    ("bet CVn", "HD 109358", 188.43142838, 41.35877669),
    ("bet Com", "HD 114710", 197.96428161, 27.88210537),
    ("18 Sco", "HD 146233", 243.90633606, -8.37164116),
]
DEMO_SITE = "kpno"
DEMO_NIGHT_LOCAL = "2027-03-16"
# 2027-03-16 18:00 MST = 2027-03-17 01:00 UTC; the night is searched from there for 14 h.
DEMO_START_UTC = "2027-03-17T01:00:00"
DEMO_SUN_LIMIT_DEG = -12.0  # nautical twilight: the part of the night shown


def register(sub):
    p = sub.add_parser("demo", help="run the sky model through the bundled demo night")
    p.add_argument("--json", action="store_true", help="print JSON instead of the table")
    p.set_defaults(func=run)


def demo_night(step_min: float = 60.0):
    """Sky brightness for the demo stars through the demo night.

    Returns (stars, times, SkyBrightness) with times every ``step_min`` minutes, on the hour,
    while the Sun is below -12 deg.
    """
    import astropy.units as u
    import numpy as np
    from astropy.coordinates import SkyCoord
    from astropy.time import Time

    from ..sky import SkyModel

    model = SkyModel(DEMO_SITE)
    start = Time(DEMO_START_UTC, scale="utc")
    grid = start + np.arange(0, 14 * 60 + 1, step_min) * u.min
    sm = model.sun_moon(grid)
    dark = sm.sun_alt_deg < DEMO_SUN_LIMIT_DEG
    times = grid[dark]
    coords = SkyCoord([s[2] for s in DEMO_STARS] * u.deg, [s[3] for s in DEMO_STARS] * u.deg)
    return DEMO_STARS, times, model.brightness(coords, times), model


def format_demo(stars, times, b, model) -> str:
    import numpy as np

    tz = model.site.tz
    local = [t.to_datetime(timezone=tz).strftime("%H:%M") for t in times]
    lines = [f"skyaware-sched demo: sky brightness through the night of {DEMO_NIGHT_LOCAL} "
             f"at {model.site.id} ({model.site.name})",
             f"V mag/arcsec^2; 'solar' = moonlight + twilight + zodiacal light (what biases "
             f"RVs), 'total' adds airglow and light pollution. k_V = {model.extinction}, "
             f"dark zenith {model.site.dark_zenith_v} V.",
             "",
             "hour (local)  " + " ".join(f"{h:>5} " for h in local),
             "Sun alt       " + " ".join(f"{a:5.1f} " for a in b.sun_alt_deg),
             "Moon alt      " + " ".join(f"{a:5.1f} " for a in b.moon_alt_deg),
             "Moon lit %    " + " ".join(f"{100 * f:5.0f} " for f in b.moon_illumination),
             ""]

    def row(label, values, fmt="{:5.1f}", flags=None):
        flags = flags if flags is not None else [" "] * len(values)
        cells = ["    - " if not np.isfinite(v) else fmt.format(v) + f for v, f in zip(values, flags)]
        return f"  {label:<12}" + " ".join(cells)

    low = model.site.min_altitude_deg
    for i, (name, hd, _, _) in enumerate(stars):
        up = b.target_alt_deg[i] > 0
        lines.append(f"{name} ({hd})")
        alt = b.target_alt_deg[i]
        lines.append(row("alt", np.where(up, alt, np.nan),
                         flags=["*" if a < low else " " for a in alt]))
        lines.append(row("moon sep", np.where(up, b.moon_sep_deg[i], np.nan)))
        lines.append(row("solar sky", np.where(up, b.solar_sb[i], np.nan), "{:5.2f}"))
        lines.append(row("total sky", np.where(up, b.total_sb[i], np.nan), "{:5.2f}"))
    lines.append("")
    lines.append(f"'-': star below the horizon; '*': below the site's {low:g} deg altitude "
                 "limit. Sky model: docs/sky.md.")
    return "\n".join(lines)


def run(args):
    import sys

    from ._common import dumps
    from .sky import collect_warnings

    with collect_warnings() as notes:
        stars, times, b, model = demo_night()
    for note in notes:
        print(f"skyaware-sched demo: warning: {note}", file=sys.stderr)
    if args.json:
        print(dumps({"site": model.site.id, "night_local": DEMO_NIGHT_LOCAL,
                     "times_utc": [t.isot for t in times],
                     "sun_alt_deg": b.sun_alt_deg, "moon_alt_deg": b.moon_alt_deg,
                     "moon_illumination": b.moon_illumination,
                     "stars": [{"name": s[0], "hd": s[1], "ra_deg": s[2], "dec_deg": s[3],
                                "alt_deg": b.target_alt_deg[i], "moon_sep_deg": b.moon_sep_deg[i],
                                "solar_sb": b.solar_sb[i], "total_sb": b.total_sb[i],
                                "moon_sb": b.components["moon"][i]}
                               for i, s in enumerate(stars)],
                     "warnings": notes}))
    else:
        print(format_demo(stars, times, b, model))
    return 0
