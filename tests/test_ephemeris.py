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


def test_sun_moon_altaz_match_astropy(night):
    times, sm = night
    for body, alt, az in (("sun", sm.sun_alt_deg, sm.sun_az_deg),
                          ("moon", sm.moon_alt_deg, sm.moon_az_deg)):
        ref = _altaz(get_body(body, times, SITE.location), times, SITE.location)
        np.testing.assert_allclose(alt, ref.alt.deg, atol=1e-6)
        daz = (az - ref.az.deg + 180) % 360 - 180
        assert np.max(np.abs(daz * np.cos(np.radians(alt)))) < 1e-6


def test_moon_phase_illumination_and_distance(night):
    times, sm = night
    sun = get_body("sun", times, SITE.location)
    moon = get_body("moon", times, SITE.location)
    # topocentric phase angle from elongation (astroplan's formula, topocentric bodies)
    elong = sun.separation(moon, origin_mismatch="ignore").rad
    alpha = np.degrees(np.arctan2(sun.distance * np.sin(elong),
                                  moon.distance - sun.distance * np.cos(elong)))
    np.testing.assert_allclose(sm.moon_phase_angle_deg, alpha.value, atol=1e-3)
    np.testing.assert_allclose(sm.moon_illumination,
                               0.5 * (1 + np.cos(np.radians(alpha.value))), atol=1e-5)
    np.testing.assert_allclose(sm.moon_distance_km, moon.distance.km, rtol=1e-9)
    geo = get_body("moon", times)
    np.testing.assert_allclose(sm.earth_moon_distance_km, geo.distance.km, atol=2.0)
    # 2027-03-16/17: waxing gibbous, 65-70 % lit (full Moon on 2027-03-22)
    assert 0.6 < sm.moon_illumination.mean() < 0.75


def test_separations_match_astropy(night, targets):
    times, sm = night
    geo = sm.target_altaz(targets)
    ref_t = _altaz(targets[:, None], times[None, :], SITE.location)
    ref_m = _altaz(get_body("moon", times, SITE.location), times, SITE.location)
    ref = ref_t.separation(ref_m[None, :]).deg
    np.testing.assert_allclose(sm.moon_separation_deg(geo), ref, atol=1e-3)
    ref_s = _altaz(get_body("sun", times, SITE.location), times, SITE.location)
    np.testing.assert_allclose(sm.sun_separation_deg(geo), ref_t.separation(ref_s[None, :]).deg,
                               atol=1e-3)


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
