"""Moonless, sunless (dark) sky: KS91 eq. 2, split into what is sunlight and what is not.

Krisciunas & Schaefer 1991 eq. 2 gives the dark sky at zenith distance Z from its zenith
value B_zen (the van Rhijn-like X factor for a glowing layer, and extinction):

    B_0(Z) = B_zen 10^(-0.4 k (X(Z) - 1)) X(Z),     X(Z) = (1 - 0.96 sin^2 Z)^-0.5.

A site's measured dark zenith sky (``Site.dark_zenith_v``) contains three things:

- light pollution, a fraction ``Site.light_pollution_fraction`` of the zenith flux (not
  solar-type; it follows eq. 2 here, i.e. no azimuth dependence: a simplification);
- zodiacal light (solar-type): the zodiacal brightness at the reference pointing of the
  measurement, taken as Leinert Table 17 at helioecliptic longitude 135 deg and ecliptic
  latitude 45 deg (23.16 V above the atmosphere, 23.31 at Kitt Peak's zenith);
  with La Palma's 21.9 it reproduces Benn & Ellison 1998's airglow : zodiacal = 2.5 : 1;
- the rest: airglow and the non-solar continuum (scattered starlight, faint sources), not
  solar-type, following eq. 2.

The zodiacal part is removed from the dark sky and computed instead, direction by direction
and time by time (:mod:`.zodiacal`), so that nothing is counted twice: a sky that looks at
the reference pointing gets back exactly ``Site.dark_zenith_v`` at zenith.
"""
from __future__ import annotations

import warnings

import numpy as np

from .moon import ks91_airmass
from .units import sb_to_nl
from .zodiacal import zodiacal_nl

__all__ = ["ks91_dark_sky_nl", "DarkSkySplit", "split_dark_sky",
           "ZODIACAL_REFERENCE_LON_DEG", "ZODIACAL_REFERENCE_LAT_DEG"]

ZODIACAL_REFERENCE_LON_DEG = 135.0
ZODIACAL_REFERENCE_LAT_DEG = 45.0
_MIN_AIRGLOW_FRACTION = 0.05


def ks91_dark_sky_nl(zenith_nl, zenith_deg, extinction):
    """KS91 eq. 2: dark-sky brightness (nL) at zenith distance Z from its zenith value."""
    x = ks91_airmass(zenith_deg)
    return np.asarray(zenith_nl) * 10.0 ** (-0.4 * np.asarray(extinction) * (x - 1.0)) * x


class DarkSkySplit:
    """Zenith fluxes (nL) of a site's dark sky: airglow+continuum, light pollution, zodiacal."""

    def __init__(self, total_nl: float, airglow_nl: float, light_pollution_nl: float,
                 zodiacal_nl: float):
        self.total_nl = total_nl
        self.airglow_nl = airglow_nl
        self.light_pollution_nl = light_pollution_nl
        self.zodiacal_nl = zodiacal_nl

    def __repr__(self):
        return (f"DarkSkySplit(total={self.total_nl:.1f} nL, airglow={self.airglow_nl:.1f}, "
                f"light_pollution={self.light_pollution_nl:.1f}, zodiacal={self.zodiacal_nl:.1f})")


def split_dark_sky(dark_zenith_v: float, light_pollution_fraction: float,
                   extinction: float) -> DarkSkySplit:
    """Split a measured dark zenith V (mag/arcsec^2) into its parts (see the module)."""
    total = float(sb_to_nl(dark_zenith_v))
    lp = light_pollution_fraction * total
    zodi = float(zodiacal_nl(ZODIACAL_REFERENCE_LON_DEG, ZODIACAL_REFERENCE_LAT_DEG, 0.0,
                             extinction))
    airglow = total - lp - zodi
    if airglow < _MIN_AIRGLOW_FRACTION * total:
        warnings.warn(f"dark zenith sky {dark_zenith_v} V with light-pollution fraction "
                      f"{light_pollution_fraction} leaves almost nothing for airglow once the "
                      f"zodiacal light is removed; airglow set to {_MIN_AIRGLOW_FRACTION:.0%} "
                      "of the zenith sky", stacklevel=2)
        airglow = _MIN_AIRGLOW_FRACTION * total
    return DarkSkySplit(total, airglow, lp, zodi)
