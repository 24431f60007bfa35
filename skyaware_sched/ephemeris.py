"""Sun and Moon geometry computed once per time, and fast target alt/az for many targets.

:class:`SunMoon` evaluates the Sun and the Moon once per time (vectorised over times) with
astropy's builtin (ERFA) ephemeris, offline: topocentric refraction-free altitude and
azimuth, Moon phase angle, illuminated fraction and distances, and unit vectors for fast
separations. :meth:`SunMoon.target_altaz` then gives the apparent, refraction-free
altitude/azimuth of many targets at all times, shaped ``(n_targets, n_times)``, with plain
numpy instead of one astropy transform per target:

    u_topo(target, t) = R_ENU(lat, lon) . C2T(t) . normalise(u_ICRS(target) + v_obs(t) / c)

- ``C2T(t)`` is the IAU 2006/2000A celestial-to-terrestrial matrix (``erfa.c2t06a``:
  frame bias, precession-nutation, Earth rotation angle from UT1 and polar motion from the
  IERS tables of astropy-iers-data), computed once per time;
- ``v_obs`` is the observer's barycentric velocity (Earth's orbit, ``erfa.epv00``, plus the
  site's diurnal velocity), giving annual and diurnal aberration to first order in v/c
  (the neglected second-order term is ~1e-8 rad);
- ``R_ENU`` turns Earth-fixed axes into east/north/up at the site's geodetic latitude and
  longitude, as astropy's ``AltAz`` frame does.

Neglected: gravitational light deflection by the Sun (< 0.01 arcsec more than 45 deg from
the Sun, 1.75 arcsec at the limb), the stars' parallax and proper motion since the
coordinates' epoch (the targets' ICRS RA/Dec are used as given). Measured agreement with
astropy ``AltAz(pressure=0)``: 0.07 arcsec at worst, 0.004 arcsec median
(``tests/test_ephemeris.py`` requires < 0.01 deg = 36 arcsec and < 0.5 arcsec).
Altitudes are geometric (no refraction) everywhere in the sky model: the KS91 and twilight
fits are functions of true zenith distance, and refraction only matters within a few
degrees of the horizon.
"""
from __future__ import annotations

from dataclasses import dataclass

import astropy.units as u
import erfa
import numpy as np
from astropy.coordinates import AltAz, EarthLocation, SkyCoord, get_body
from astropy.time import Time
from astropy.utils import iers

from .errors import InputError

__all__ = ["SunMoon", "TargetAltAz", "as_time_array", "target_unit_vectors",
           "MEAN_EARTH_MOON_DISTANCE_KM"]

#: Mean Earth-Moon distance used as the reference of the KS91 illuminance (60.27 Earth
#: radii, skycalc's value; 384,400 km).
MEAN_EARTH_MOON_DISTANCE_KM = 384_400.0

_C_AU_PER_DAY = 173.14463267424034  # speed of light, au/day (IAU 2012 au)


def as_time_array(times) -> Time:
    """``times`` as a 1-D UTC :class:`~astropy.time.Time` (a scalar becomes shape (1,))."""
    if not isinstance(times, Time):
        from .times import parse_time

        if isinstance(times, (list, tuple, np.ndarray)):
            times = Time([parse_time(t) for t in np.ravel(times)])
        else:
            times = parse_time(times)
    times = times.utc
    if times.isscalar:
        times = times.reshape((1,))
    return times.ravel()


def target_unit_vectors(targets) -> np.ndarray:
    """ICRS unit vectors (n, 3) of a SkyCoord or of an object with ``.coords``."""
    coords = getattr(targets, "coords", targets)
    if not isinstance(coords, SkyCoord):
        raise InputError(f"targets must be a SkyCoord or have .coords (got "
                         f"{type(targets).__name__})", field="targets")
    icrs = coords.icrs
    if icrs.isscalar:
        icrs = icrs.reshape((1,))
    ra = icrs.ra.rad.ravel()
    dec = icrs.dec.rad.ravel()
    cd = np.cos(dec)
    return np.stack([cd * np.cos(ra), cd * np.sin(ra), np.sin(dec)], axis=-1)


def _altaz_from_enu(enu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(alt, az) in degrees from east/north/up unit vectors (..., 3); az from north to east."""
    alt = np.degrees(np.arcsin(np.clip(enu[..., 2], -1.0, 1.0)))
    az = np.degrees(np.arctan2(enu[..., 0], enu[..., 1])) % 360.0
    return alt, az


def _enu_from_altaz(alt_deg, az_deg) -> np.ndarray:
    alt = np.radians(alt_deg)
    az = np.radians(az_deg)
    ca = np.cos(alt)
    return np.stack([ca * np.sin(az), ca * np.cos(az), np.sin(alt)], axis=-1)


@dataclass(frozen=True)
class TargetAltAz:
    """Apparent, refraction-free target directions, arrays shaped (n_targets, n_times)."""

    alt_deg: np.ndarray
    az_deg: np.ndarray
    enu: np.ndarray  # (n_targets, n_times, 3) east/north/up unit vectors

    @property
    def zenith_deg(self) -> np.ndarray:
        return 90.0 - self.alt_deg


class SunMoon:
    """Sun and Moon geometry at ``times`` seen from ``location``, computed once per time.

    Parameters
    ----------
    times : astropy Time (scalar or 1-D), ISO string(s)
        UTC unless the Time says otherwise.
    location : EarthLocation or :class:`skyaware_sched.sites.Site`

    Attributes (arrays of length n_times unless stated)
    ----------
    sun_alt_deg, sun_az_deg, moon_alt_deg, moon_az_deg :
        topocentric, refraction-free altitude / azimuth (azimuth from north through east).
    moon_phase_angle_deg :
        Sun-Moon-observer angle, 0 = full, 180 = new.
    moon_illumination :
        illuminated fraction of the disk, (1 + cos(phase angle)) / 2.
    moon_distance_km :
        observer-Moon (topocentric) distance; ``earth_moon_distance_km`` is geocentric.
    sun_enu, moon_enu : (n_times, 3)
        east/north/up unit vectors (for separations with :meth:`target_altaz` output).
    sun_gcrs_unit, moon_gcrs_unit : (n_times, 3)
        topocentric directions on GCRS (= ICRS-parallel) axes.
    sun_ecliptic_lon_deg :
        the Sun's ecliptic longitude (mean ecliptic and equinox of J2000).
    """

    def __init__(self, times, location):
        if hasattr(location, "location") and not isinstance(location, EarthLocation):
            location = location.location  # a Site
        if not isinstance(location, EarthLocation):
            raise InputError("location must be an EarthLocation or a Site", field="location")
        self.times = as_time_array(times)
        self.location = location
        t = self.times
        # Beyond the IERS tables astropy warns (UT1, polar motion) and carries on; the
        # caller's warning filters decide what is shown (the CLI prints one line).
        sun = get_body("sun", t, location)
        moon = get_body("moon", t, location)
        frame = AltAz(obstime=t, location=location, pressure=0 * u.hPa)
        sun_aa = sun.transform_to(frame)
        moon_aa = moon.transform_to(frame)
        self._c2t = self._celestial_to_enu(t, location)
        self._v_obs = self._observer_velocity_c(t, location)

        self.sun_alt_deg = np.asarray(sun_aa.alt.deg, dtype=float)
        self.sun_az_deg = np.asarray(sun_aa.az.deg, dtype=float)
        self.moon_alt_deg = np.asarray(moon_aa.alt.deg, dtype=float)
        self.moon_az_deg = np.asarray(moon_aa.az.deg, dtype=float)
        self.sun_enu = _enu_from_altaz(self.sun_alt_deg, self.sun_az_deg)
        self.moon_enu = _enu_from_altaz(self.moon_alt_deg, self.moon_az_deg)

        s = sun.cartesian.xyz.to_value(u.km).T  # (n, 3) observer -> Sun
        m = moon.cartesian.xyz.to_value(u.km).T  # (n, 3) observer -> Moon
        self.sun_distance_km = np.linalg.norm(s, axis=1)
        self.moon_distance_km = np.linalg.norm(m, axis=1)
        geo = moon.frame.obsgeoloc.xyz.to_value(u.km).T  # geocentre -> observer
        self.earth_moon_distance_km = np.linalg.norm(m + geo, axis=1)
        self.sun_gcrs_unit = s / self.sun_distance_km[:, None]
        self.moon_gcrs_unit = m / self.moon_distance_km[:, None]
        moon_to_sun = s - m
        moon_to_obs = -m
        cos_phase = np.sum(moon_to_sun * moon_to_obs, axis=1) / (
            np.linalg.norm(moon_to_sun, axis=1) * self.moon_distance_km)
        self.moon_phase_angle_deg = np.degrees(np.arccos(np.clip(cos_phase, -1.0, 1.0)))
        self.moon_illumination = 0.5 * (1.0 + cos_phase)
        eps = np.radians(84381.406 / 3600.0)  # IAU 2006 obliquity of J2000
        x, y, z = self.sun_gcrs_unit.T
        self.sun_ecliptic_lon_deg = np.degrees(
            np.arctan2(np.cos(eps) * y + np.sin(eps) * z, x)) % 360.0

    def __len__(self) -> int:
        return len(self.times)

    # --- targets -----------------------------------------------------------------------
    @staticmethod
    def _celestial_to_enu(t: Time, location: EarthLocation) -> np.ndarray:
        """(n_times, 3, 3) matrices from GCRS axes to the site's east/north/up axes."""
        table = iers.earth_orientation_table.get()
        xp, yp = table.pm_xy(t)
        tt, ut1 = t.tt, t.ut1
        c2t = erfa.c2t06a(tt.jd1, tt.jd2, ut1.jd1, ut1.jd2,
                          xp.to_value(u.rad), yp.to_value(u.rad))
        lon = location.geodetic.lon.rad
        lat = location.geodetic.lat.rad
        sl, cl, sp, cp = np.sin(lon), np.cos(lon), np.sin(lat), np.cos(lat)
        enu = np.array([[-sl, cl, 0.0],
                        [-sp * cl, -sp * sl, cp],
                        [cp * cl, cp * sl, sp]])
        return np.einsum("ij,njk->nik", enu, c2t)

    @staticmethod
    def _observer_velocity_c(t: Time, location: EarthLocation) -> np.ndarray:
        """(n_times, 3) barycentric velocity of the observer in units of c (GCRS axes)."""
        tdb = t.tdb
        _, pvb = erfa.epv00(tdb.jd1, tdb.jd2)
        v_earth = pvb["v"] / _C_AU_PER_DAY
        _, vel = location.get_gcrs_posvel(t)
        v_site = vel.xyz.to_value(u.km / u.s).T / 299_792.458
        return v_earth + v_site

    def target_altaz(self, targets) -> TargetAltAz:
        """Apparent refraction-free alt/az of many targets at all times, (n_targets, n_times).

        ``targets``: a SkyCoord (any shape, flattened) or an object with ``.coords``.
        """
        p = target_unit_vectors(targets)  # (n, 3)
        app = p[:, None, :] + self._v_obs[None, :, :]  # first-order aberration
        app /= np.linalg.norm(app, axis=-1, keepdims=True)
        enu = np.einsum("mij,nmj->nmi", self._c2t, app, optimize=True)
        alt, az = _altaz_from_enu(enu)
        return TargetAltAz(alt_deg=alt, az_deg=az, enu=enu)

    def moon_separation_deg(self, target: TargetAltAz) -> np.ndarray:
        """Target-Moon angular separation (degrees), (n_targets, n_times)."""
        return _angle_deg(target.enu, self.moon_enu[None, :, :])

    def sun_separation_deg(self, target: TargetAltAz) -> np.ndarray:
        """Target-Sun angular separation (degrees), (n_targets, n_times)."""
        return _angle_deg(target.enu, self.sun_enu[None, :, :])


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit vectors along the last axis from the chord, 2 asin(|a - b| / 2)
    (accurate to ~1e-8 rad everywhere, unlike acos of the dot product near 0)."""
    d = a - b
    chord = np.sqrt(np.einsum("...i,...i->...", d, d))
    return np.degrees(2.0 * np.arcsin(np.minimum(chord * 0.5, 1.0)))
