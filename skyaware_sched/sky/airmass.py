"""Airmass formulas used by the sky model (each cited where it enters)."""
from __future__ import annotations

import numpy as np

__all__ = ["kasten_young_airmass", "noll_airmass"]


def kasten_young_airmass(zenith_deg):
    """Kasten & Young 1989 (Appl. Opt. 28, 4735) relative optical airmass; finite at the
    horizon (38.1 at Z = 90 deg); Z capped at 90 deg. Used for reported airmass, twilight."""
    z = np.minimum(np.asarray(zenith_deg, dtype=float), 90.0)
    return 1.0 / (np.cos(np.radians(z)) + 0.50572 * (96.07995 - z) ** -1.6364)


def noll_airmass(zenith_deg):
    """Extinction airmass for light from outside the atmosphere used by Noll et al. 2012
    (A&A 543, A92) for the zodiacal light: X = 1 / (cos Z + 0.025 exp(-11 cos Z))."""
    c = np.cos(np.radians(np.minimum(np.asarray(zenith_deg, dtype=float), 90.0)))
    return 1.0 / (c + 0.025 * np.exp(-11.0 * c))
