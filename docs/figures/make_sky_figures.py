"""Make docs/figures/sky_night.png: sky brightness at a target through a night with the Moon
up against a moonless night (Kitt Peak, 20 LMi = HD 86728).

    python docs/figures/make_sky_figures.py
"""
from __future__ import annotations

from pathlib import Path

import astropy.units as u
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from astropy.coordinates import SkyCoord  # noqa: E402
from astropy.time import Time  # noqa: E402

from skyaware_sched.sky import SkyModel  # noqa: E402

OUT = Path(__file__).with_name("sky_night.png")
TARGET = ("20 LMi (HD 86728)", SkyCoord(150.24996759 * u.deg, 31.92176198 * u.deg))
# local evening 18:00 MST (UTC-7) -> next morning 07:00
NIGHTS = {"Moon up: 2027-03-16, waxing gibbous": "2027-03-17T01:00",
          "moonless: 2027-03-08, new Moon": "2027-03-09T01:00"}


def main():
    model = SkyModel("kpno")
    hours = np.linspace(0, 13, 13 * 30 + 1)  # every 2 min
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(12, 7.5), sharex=True,
                                  gridspec_kw={"height_ratios": [2.2, 1]})
    colours = ["tab:blue", "black"]
    for (label, start), colour in zip(NIGHTS.items(), colours):
        times = Time(start) + hours * u.hour
        b = model.brightness(TARGET[1], times)
        local = hours + 18.0
        up = b.target_alt_deg[0] > 0
        ax.plot(local[up], b.total_sb[0][up], color=colour, lw=2, label=f"{label}: total")
        ax.plot(local[up], b.solar_sb[0][up], color=colour, lw=1.5, ls="--",
                label=f"{label}: solar-type (moon + twilight + zodiacal)")
        if colour == "tab:blue":
            moon = b.components["moon"][0]
            ax.plot(local[up], np.where(np.isfinite(moon), moon, np.nan)[up], color=colour,
                    lw=1, ls=":", label="moonlight alone")
            ax2.plot(local, b.moon_alt_deg, color="tab:blue", lw=1.5,
                     label=f"Moon altitude ({100 * b.moon_illumination.mean():.0f}% lit)")
            ax2.plot(local, b.target_alt_deg[0], color="tab:green", lw=1.5,
                     label=f"{TARGET[0]} altitude")
            ax2.plot(local, b.sun_alt_deg, color="tab:orange", lw=1.5, label="Sun altitude")
            dark = b.sun_alt_deg < -18
        else:
            ax.plot(local[up], b.components["zodiacal"][0][up], color=colour, lw=1, ls=":",
                    label="moonless: zodiacal light alone")
    for a in (ax, ax2):
        edges = np.flatnonzero(np.diff(dark.astype(int)))
        a.axvspan(local[0], local[edges[0]], color="0.9", zorder=0)
        a.axvspan(local[edges[-1]], local[-1], color="0.9", zorder=0)
    ax.invert_yaxis()
    ax.set_ylabel("V mag / arcsec$^2$ (brighter up)")
    ax.set_title(f"Sky at {TARGET[0]}, Kitt Peak (k_V = {model.extinction}, dark zenith "
                 f"{model.site.dark_zenith_v})\ngrey: Sun above -18 deg", fontsize=10)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.set_ylim(24.0, 17.0)
    ax.grid(alpha=0.3)
    ax2.axhline(0, color="0.5", lw=0.8)
    ax2.set_ylim(-40, 90)
    ax2.set_ylabel("altitude (deg)")
    ax2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax2.grid(alpha=0.3)
    ticks = np.arange(18, 32, 2)
    ax2.set_xticks(ticks, [f"{int(t % 24):02d}:00" for t in ticks])
    ax2.set_xlabel("local time (MST)")
    fig.tight_layout()
    fig.savefig(OUT, dpi=130)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
