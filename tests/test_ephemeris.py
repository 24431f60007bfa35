"""SunMoon and the vectorised target alt/az against astropy's own transforms."""
import warnings

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import AltAz, SkyCoord, get_body
from astropy.time import Time

from skyaware_sched import InputError
from skyaware_sched.ephemeris import SunMoon
from skyaware_sched.sites import load_site

SITE = load_site("kpno")


@pytest.fixture(scope="module")
def night():
    times = Time("2027-03-17T01:00") + np.linspace(0, 14, 60) * u.hour
    return times, SunMoon(times, SITE)


@pytest.fixture(scope="module")
def targets():
    rng = np.random.default_rng(42)
    n = 40
    return SkyCoord(rng.uniform(0, 360, n) * u.deg,
                    np.degrees(np.arcsin(rng.uniform(-1, 1, n))) * u.deg)


def _altaz(coord, times, location):
    return coord.transform_to(AltAz(obstime=times, location=location, pressure=0 * u.hPa))


def test_target_altaz_matches_astropy(night, targets):
    times, sm = night
    ours = sm.target_altaz(targets)
    assert ours.alt_deg.shape == (len(targets), len(times))
    ref = _altaz(targets[:, None], times[None, :], SITE.location)
    a = SkyCoord(ours.az_deg * u.deg, ours.alt_deg * u.deg, frame="altaz")
    b = SkyCoord(ref.az, ref.alt, frame="altaz")
    sep_arcsec = a.separation(b).arcsec
    assert sep_arcsec.max() < 0.5  # contract: < 0.01 deg = 36 arcsec; measured ~0.07
    assert np.abs(ours.alt_deg - ref.alt.deg).max() * 3600 < 0.5


def _sep_arcsec(alt1, az1, alt2, az2):
    a = SkyCoord(az1 * u.deg, alt1 * u.deg, frame="altaz")
    return a.separation(SkyCoord(az2 * u.deg, alt2 * u.deg, frame="altaz")).arcsec


def test_sun_moon_altaz_match_astropy(night):
    """Sun: same ephemeris (ERFA epv00) as astropy, < 0.1 arcsec. Moon: ERFA moon98 here,
    astropy's builtin Meeus/ELP series there; both ~7 arcsec from DE421, < 0.01 deg apart."""
    times, sm = night
    ref = _altaz(get_body("sun", times, SITE.location), times, SITE.location)
    assert _sep_arcsec(sm.sun_alt_deg, sm.sun_az_deg, ref.alt.deg, ref.az.deg).max() < 0.1
    ref = _altaz(get_body("moon", times, SITE.location), times, SITE.location)
    assert _sep_arcsec(sm.moon_alt_deg, sm.moon_az_deg, ref.alt.deg, ref.az.deg).max() < 36.0


def test_moon_against_jpl_de421():
    """Geocentric Moon (moon98) against JPL DE421 (the ``de421`` package, via jplephem)."""
    import de421
    from jplephem.ephem import Ephemeris

    times = Time("2027-01-01") + np.linspace(0, 300, 400) * u.day  # inside the IERS tables
    sm = SunMoon(times, SITE)
    de = Ephemeris(de421).position("moon", times.tdb.jd).T  # km, geocentric, ICRF axes
    assert np.abs(sm.earth_moon_distance_km - np.linalg.norm(de, axis=1)).max() < 15.0
    # topocentric direction from DE421: subtract the observer's geocentric position
    obs, _ = SITE.location.get_gcrs_posvel(times)
    topo = de - obs.xyz.to_value(u.km).T
    topo /= np.linalg.norm(topo, axis=1)[:, None]
    cos = np.clip(np.sum(topo * sm.moon_gcrs_unit, axis=1), -1, 1)
    assert np.degrees(np.arccos(cos)).max() * 3600 < 15.0


def test_moon_phase_illumination_and_distance(night):
    times, sm = night
    sun = get_body("sun", times, SITE.location)
    moon = get_body("moon", times, SITE.location)
    # topocentric phase angle from elongation (astroplan's formula, topocentric bodies)
    elong = sun.separation(moon, origin_mismatch="ignore").rad
    alpha = np.degrees(np.arctan2(sun.distance * np.sin(elong),
                                  moon.distance - sun.distance * np.cos(elong)))
    np.testing.assert_allclose(sm.moon_phase_angle_deg, alpha.value, atol=0.01)
    np.testing.assert_allclose(sm.moon_illumination,
                               0.5 * (1 + np.cos(np.radians(alpha.value))), atol=1e-4)
    np.testing.assert_allclose(sm.moon_distance_km, moon.distance.km, atol=60.0)
    np.testing.assert_allclose(sm.sun_distance_km, sun.distance.km, rtol=1e-7)
    geo = get_body("moon", times)
    np.testing.assert_allclose(sm.earth_moon_distance_km, geo.distance.km, atol=60.0)
    # 2027-03-16/17: waxing gibbous, 65-70 % lit (full Moon on 2027-03-22)
    assert 0.6 < sm.moon_illumination.mean() < 0.75


def test_separations_match_astropy(night, targets):
    times, sm = night
    geo = sm.target_altaz(targets)
    ref_t = _altaz(targets[:, None], times[None, :], SITE.location)
    ref_m = _altaz(get_body("moon", times, SITE.location), times, SITE.location)
    ref = ref_t.separation(ref_m[None, :]).deg
    np.testing.assert_allclose(sm.moon_separation_deg(geo), ref, atol=0.01)
    ref_s = _altaz(get_body("sun", times, SITE.location), times, SITE.location)
    np.testing.assert_allclose(sm.sun_separation_deg(geo), ref_t.separation(ref_s[None, :]).deg,
                               atol=1e-4)


def test_sun_ecliptic_longitude(night):
    times, sm = night
    from astropy.coordinates import GeocentricMeanEcliptic
    ref = get_body("sun", times).transform_to(GeocentricMeanEcliptic(equinox="J2000")).lon.deg
    d = (sm.sun_ecliptic_lon_deg - ref + 180) % 360 - 180
    assert np.abs(d).max() < 0.01


def test_scalar_time_targets_with_coords_attribute_and_bad_input():
    sm = SunMoon(Time("2027-03-15T06:00"), SITE)
    assert len(sm) == 1 and sm.sun_alt_deg.shape == (1,)

    class Table:
        coords = SkyCoord([150.0, 10.0] * u.deg, [20.0, -5.0] * u.deg)

    assert sm.target_altaz(Table()).alt_deg.shape == (2, 1)
    assert sm.target_altaz(SkyCoord(150 * u.deg, 20 * u.deg)).alt_deg.shape == (1, 1)
    with pytest.raises(InputError):
        sm.target_altaz([150.0, 20.0])
    with pytest.raises(InputError):
        SunMoon(Time("2027-03-15T06:00"), "kpno")


def test_far_future_time_warns_and_still_gives_a_result():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sm = SunMoon(Time("2045-03-15T06:00"), SITE)
    assert caught  # beyond the IERS tables
    assert np.isfinite(sm.sun_alt_deg).all() and np.isfinite(sm.moon_alt_deg).all()
