"""Twilight: scattered sunlight for Sun altitudes between -18 and 0 deg.

Zenith: Patat, Ugolnikov & Postylyakov 2006 (A&A 455, 385) fitted the total V zenith sky at
Paranal as

    mu_V = 11.84 + 1.518 x - 0.057 x^2,   x = zenith distance of the Sun - 95 deg,

for 95-105 deg (Sun altitude -5 to -15 deg). The fit includes Paranal's night sky. Its value
at x = 13 (Sun at -18 deg) is mu_N = 21.94 V, which is Paranal's dark zenith near the
2005 solar minimum, when the data were taken; that is the night sky taken out, in flux:

    B_twi,zen(h) = B(mu_V(x)) - B(mu_N)   (nL),   0 for h <= -18 deg,

so that the twilight term vanishes at -18 deg and the total is continuous with the night
sky of any site (mu_V rises monotonically up to x = 13.3). Between -5 and 0 deg the fit is
continued as a straight line with its slope at x = 0 (1.518 mag/deg; not validated: EPRV
observations do not start before nautical twilight); above 0 deg the 0-deg value is kept.

Direction: the all-sky-camera fit of Yoachim et al. (rubin_sim ``twilight_func``; Canon
G band, the closest to V) multiplies the zenith twilight by

    10^(a (X - 1)) x 10^(b cos(dAz) (X - 1))  [second factor only toward the Sun, cos dAz > 0]

with a = 0.2977, b = 0.3164, X the airmass (Kasten & Young 1989) and dAz the azimuth from
the Sun. The fit used X <~ 2.5; X is held at 3 beyond that (the factor would otherwise
explode toward the horizon). Valid: Sun altitudes -18 to about -5 deg, airmass <~ 2.5-3;
site differences (altitude, aerosols) in twilight are ignored.
"""
from __future__ import annotations

import numpy as np

from .airmass import kasten_young_airmass
from .units import sb_to_nl

__all__ = ["patat_zenith_total_sb", "twilight_zenith_nl", "twilight_nl",
           "TWILIGHT_END_SUN_ALT_DEG", "TWILIGHT_AIRMASS_TERM", "TWILIGHT_AZIMUTH_TERM",
           "TWILIGHT_MAX_AIRMASS"]

TWILIGHT_END_SUN_ALT_DEG = -18.0
TWILIGHT_AIRMASS_TERM = 0.2977   # rubin_sim TwilightInterp fit, Canon G band
TWILIGHT_AZIMUTH_TERM = 0.3164
TWILIGHT_MAX_AIRMASS = 3.0
_P0, _P1, _P2 = 11.84, 1.518, -0.057  # Patat et al. 2006, V
_X_END = -TWILIGHT_END_SUN_ALT_DEG - 5.0  # 13


def _patat(x):
    return _P0 + _P1 * x + _P2 * x * x


NIGHT_SKY_IN_PATAT_FIT = float(_patat(_X_END))  # 21.94 V mag/arcsec^2


def patat_zenith_total_sb(sun_alt_deg):
    """Total (twilight + Paranal night) zenith V sky of Patat et al. 2006, extended (module)."""
    h = np.minimum(np.asarray(sun_alt_deg, dtype=float), 0.0)
    x = np.minimum(-h - 5.0, _X_END)
    return np.where(x >= 0.0, _patat(x), _P0 + _P1 * x)


def twilight_zenith_nl(sun_alt_deg):
    """Twilight alone at the zenith (nL): Patat total minus its own night sky; 0 below -18."""
    h = np.asarray(sun_alt_deg, dtype=float)
    b = sb_to_nl(patat_zenith_total_sb(h)) - sb_to_nl(NIGHT_SKY_IN_PATAT_FIT)
    return np.where(h > TWILIGHT_END_SUN_ALT_DEG, np.maximum(b, 0.0), 0.0)


def twilight_nl(sun_alt_deg, target_zenith_deg, azimuth_from_sun_deg):
    """Twilight at a target (nL): zenith value x the airmass and azimuth terms (module)."""
    x = np.clip(kasten_young_airmass(target_zenith_deg), 1.0, TWILIGHT_MAX_AIRMASS) - 1.0
    cos_daz = np.cos(np.radians(np.asarray(azimuth_from_sun_deg, dtype=float)))
    log_factor = TWILIGHT_AIRMASS_TERM * x + TWILIGHT_AZIMUTH_TERM * np.maximum(cos_daz, 0.0) * x
    return twilight_zenith_nl(sun_alt_deg) * 10.0 ** log_factor
