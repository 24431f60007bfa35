"""Scattered moonlight: Krisciunas & Schaefer 1991 (PASP 103, 1033), "KS91".

    B_moon = f(rho) I* 10^(-0.4 k X(Z_moon)) [1 - 10^(-0.4 k X(Z))]      [nL]   (KS91 eq. 15)
    I*     = 10^(-0.4 (3.84 + 0.026 |alpha| + 4e-9 alpha^4))                      (eq. 20)
    f(rho) = 10^5.36 (1.06 + cos^2 rho) + 10^(6.15 - rho/40)                     (eq. 21)
    X(Z)   = (1 - 0.96 sin^2 Z)^-0.5                                             (eq. 3)

alpha: lunar phase angle in degrees (0 = full); rho: Moon-target separation in degrees;
Z, Z_moon: zenith distances; k: V extinction, mag/airmass. Stated accuracy 8-23%.

Choices (see docs/sky.md):

- Small separations. KS91 fitted eq. 21 at rho >= 10 deg. skycalc (Thorstensen) uses
  Rayleigh + 6.2e7 / rho^2 for 0.25 < rho <= 10 deg (KS91 eq. 19's Mie forward peak) and
  the value at 0.25 deg (the Moon's radius) below; that form gives the public check value
  7216 nL at rho = 5 deg (the exponential gives 3741 nL). skycalc's switch at 10 deg is a
  0.16 mag jump (the two aerosol terms cross at rho = 8.45 deg). ``small_separation``:
  ``"continuous"`` (default) takes the larger of the two aerosol terms below 10 deg:
  identical to skycalc below 8.45 deg and to KS91 eq. 21 from 8.45 deg up, continuous and
  monotonic; ``"skycalc"`` reproduces skycalc exactly (with its jump); ``"ks91"`` keeps
  eq. 21 everywhere (as specsim does).
- Opposition effect. Near full Moon the Moon is brighter than eq. 20 (KS91 p. 1035;
  skycalc: x1.35 at alpha = 0 tapering linearly to x1 at alpha = 7 deg; skycalc's code
  writes ``1.35 - 0.05 * fabs(istar)`` where ``fabs(alpha)`` is meant: the intended form is
  used here, continuous at 7 deg). ``opposition_effect=False`` turns it off (specsim).
- Moon distance. Eq. 20 is for the mean distance; I* scales as (384,400 km / d)^2 (skycalc:
  60.27 Earth radii / d); ``moon_distance=None`` means the mean distance (no correction, as
  in specsim and the public check values). :class:`SkyModel` passes the topocentric distance
  (+-7% in distance over an orbit is +-0.15 mag of moonlight).
- Horizon. The formula has no horizon: X(Z) is symmetric about Z = 90 deg. Moonlight is
  multiplied by a smooth (C1) taper w(h) of the Moon's geometric altitude h: w = 0 for
  h <= -1 deg, 1 for h >= +1 deg, smoothstep between (the Moon's upper limb rises at
  h ~ -0.8 deg after refraction; real extinction near the horizon, X ~ 40, is far steeper
  than KS91's X <= 5, so the taper stands for it). Z_moon is capped at 90 deg inside X.
  Target zenith distances above 90 deg are capped at 90 (sky at the horizon).
"""
from __future__ import annotations

import numpy as np

from ._angles import degrees
from .units import nl_to_sb, sb_to_nl  # noqa: F401  (re-exported: the nL conversions)

__all__ = ["ks91_moon_brightness", "ks91_moon_nl", "ks91_airmass", "moon_illuminance",
           "scattering_function", "horizon_taper", "sb_to_nl", "nl_to_sb",
           "MEAN_MOON_DISTANCE_KM", "HORIZON_TAPER_DEG"]

MEAN_MOON_DISTANCE_KM = 384_400.0  # 60.27 Earth radii (skycalc)
HORIZON_TAPER_DEG = 1.0
_SMALL_SEP_DEG = 10.0
_MOON_RADIUS_DEG = 0.25
_RAYLEIGH = 10 ** 5.36


def ks91_airmass(zenith_deg):
    """KS91 eq. 3 scattering airmass X(Z) = (1 - 0.96 sin^2 Z)^-0.5; Z capped at 90 deg."""
    z = np.radians(np.minimum(np.asarray(zenith_deg, dtype=float), 90.0))
    return 1.0 / np.sqrt(1.0 - 0.96 * np.sin(z) ** 2)


def moon_illuminance(phase_angle_deg, *, moon_distance_km=None, opposition_effect=True):
    """I*: illuminance of the Moon outside the atmosphere, KS91 eq. 20 units (see module)."""
    a = np.abs(np.asarray(phase_angle_deg, dtype=float))
    istar = 10.0 ** (-0.4 * (3.84 + 0.026 * a + 4e-9 * a ** 4))
    if opposition_effect:
        istar = istar * np.where(a < 7.0, 1.35 - 0.05 * a, 1.0)
    if moon_distance_km is not None:
        istar = istar * (MEAN_MOON_DISTANCE_KM / np.asarray(moon_distance_km, dtype=float)) ** 2
    return istar


def scattering_function(separation_deg, small_separation: str = "continuous"):
    """f(rho): KS91 eq. 21 Rayleigh + aerosol scattering, with the small-separation choice."""
    rho = np.asarray(separation_deg, dtype=float)
    rayleigh = _RAYLEIGH * (1.06 + np.cos(np.radians(rho)) ** 2)
    mie_exp = 10.0 ** (6.15 - rho / 40.0)
    mie_small = 6.2e7 / np.maximum(rho, _MOON_RADIUS_DEG) ** 2
    if small_separation == "ks91":
        mie = mie_exp
    elif small_separation == "skycalc":
        mie = np.where(rho > _SMALL_SEP_DEG, mie_exp, mie_small)
    elif small_separation == "continuous":
        mie = np.where(rho > _SMALL_SEP_DEG, mie_exp, np.maximum(mie_small, mie_exp))
    else:
        raise ValueError(f"small_separation must be continuous, skycalc or ks91, "
                         f"got {small_separation!r}")
    return rayleigh + mie


def horizon_taper(altitude_deg, width_deg: float = HORIZON_TAPER_DEG):
    """Smoothstep from 0 at altitude -width to 1 at +width (C1-continuous)."""
    s = np.clip((np.asarray(altitude_deg, dtype=float) + width_deg) / (2.0 * width_deg), 0, 1)
    return s * s * (3.0 - 2.0 * s)


def ks91_moon_nl(phase_angle, separation, moon_zenith, target_zenith, extinction, *,
                 moon_distance_km=None, opposition_effect=True,
                 small_separation="continuous", horizon_taper_deg=HORIZON_TAPER_DEG):
    """Scattered moonlight in nanoLamberts (KS91 eq. 15 with the module's choices).

    Angles are Quantities or floats in degrees; ``phase_angle`` in [-180, 180] (0 = full,
    its absolute value is used), ``separation`` in [0, 180], zenith distances in [0, 180];
    ``extinction`` in mag/airmass. numpy broadcasting over all arguments.
    """
    alpha = degrees(phase_angle, "phase_angle", -180.0, 180.0)
    rho = degrees(separation, "separation", 0.0, 180.0)
    z_moon = degrees(moon_zenith, "moon_zenith", 0.0, 180.0)
    z = degrees(target_zenith, "target_zenith", 0.0, 180.0)
    k = np.asarray(extinction, dtype=float)
    istar = moon_illuminance(alpha, moon_distance_km=moon_distance_km,
                             opposition_effect=opposition_effect)
    b = (scattering_function(rho, small_separation) * istar
         * 10.0 ** (-0.4 * k * ks91_airmass(z_moon))
         * (1.0 - 10.0 ** (-0.4 * k * ks91_airmass(z))))
    if horizon_taper_deg:
        b = b * horizon_taper(90.0 - z_moon, horizon_taper_deg)
    return b


def ks91_moon_brightness(phase_angle, separation, moon_zenith, target_zenith, extinction, *,
                         moon_distance_km=None, opposition_effect=True,
                         small_separation="continuous", horizon_taper_deg=HORIZON_TAPER_DEG):
    """Scattered moonlight surface brightness, V mag/arcsec^2 (+inf when there is none).

    Krisciunas & Schaefer 1991 eqs. 15, 20, 21, 3 and eq. 1 for the units; see the module
    docstring for the small-separation, opposition-effect, distance and horizon choices.
    """
    return nl_to_sb(ks91_moon_nl(phase_angle, separation, moon_zenith, target_zenith,
                                 extinction, moon_distance_km=moon_distance_km,
                                 opposition_effect=opposition_effect,
                                 small_separation=small_separation,
                                 horizon_taper_deg=horizon_taper_deg))
