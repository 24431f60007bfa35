"""SkyModel: shapes and components, continuity in time, offline runs, the sky/demo CLI."""
import json

import astropy.units as u
import numpy as np
import pytest
from astropy.coordinates import SkyCoord
from astropy.time import Time

from skyaware_sched.cli import main
from skyaware_sched.sky import COMPONENTS, SkyModel
from skyaware_sched.sky.units import nl_to_sb, sb_to_nl

TARGET = SkyCoord(150.0 * u.deg, 20.0 * u.deg)


@pytest.fixture(scope="module")
def kpno():
    return SkyModel("kpno")


def test_shapes_components_and_sums(kpno):
    rng = np.random.default_rng(3)
    c = SkyCoord(rng.uniform(0, 360, 7) * u.deg, rng.uniform(-30, 80, 7) * u.deg)
    times = Time("2027-03-17T02:00") + np.arange(5) * u.hour
    b = kpno.brightness(c, times)
    assert b.shape == (7, 5)
    for name in COMPONENTS:
        assert b.components[name].shape == (7, 5)
    assert set(b.is_solar) == set(COMPONENTS)
    assert [k for k, v in b.is_solar.items() if v] == ["moon", "twilight", "zodiacal"]
    np.testing.assert_allclose(sb_to_nl(b.total_sb),
                               sum(sb_to_nl(b.components[k]) for k in COMPONENTS), rtol=1e-12)
    np.testing.assert_allclose(b.solar_sb, nl_to_sb(b.solar_nl), rtol=1e-12)
    assert np.all(b.solar_sb >= b.total_sb)
    for arr in (b.sun_alt_deg, b.moon_alt_deg, b.moon_phase_angle_deg, b.moon_illumination):
        assert arr.shape == (5,)
    for arr in (b.target_alt_deg, b.airmass, b.moon_sep_deg, b.sun_sep_deg):
        assert arr.shape == (7, 5)


def test_moonless_dark_zenith_reproduces_site_value(kpno):
    """Moon down, Sun below -18: the zenith sky is the site's dark sky (zodiacal recomputed)."""
    # 2027-03-08 ~ new Moon; local midnight at Kitt Peak
    t = Time("2027-03-09T07:00")
    sm = kpno.sun_moon(t)
    assert sm.moon_alt_deg[0] < -1 and sm.sun_alt_deg[0] < -18
    zenith = SkyCoord(alt=90 * u.deg, az=0 * u.deg, frame="altaz", obstime=t,
                      location=kpno.site.location).icrs
    b = kpno.brightness(zenith, sunmoon=sm)
    assert b.components["moon"][0, 0] == np.inf and b.components["twilight"][0, 0] == np.inf
    # differs from 21.45 only through the zodiacal light at this pointing vs the reference
    assert abs(b.total_sb[0, 0] - 21.45) < 0.15
    assert 21.7 < b.solar_sb[0, 0] < 24.0  # zodiacal light only


def test_moon_makes_the_sky_brighter_and_grey_time_is_up_to_two_mag(kpno):
    t = Time("2027-03-17T05:00")  # waxing gibbous Moon high
    b = kpno.brightness(TARGET, t)
    assert b.moon_alt_deg[0] > 30
    assert b.components["moon"][0, 0] < 21.0
    assert 18.0 < b.total_sb[0, 0] < 21.0


def _fine(model, start, minutes, step_s):
    times = Time(start) + np.arange(0, minutes * 60, step_s) * u.s
    return times, model.brightness(TARGET, times)


def _max_rate(values, step_s):
    return np.max(np.abs(np.diff(values, axis=-1))) / step_s


def _crossing(model, start, hours, series):
    times = Time(start) + np.arange(0, hours * 60, 2) * u.min
    sm = model.sun_moon(times)
    s = series(sm)
    i = np.where(np.diff(np.sign(s)) != 0)[0][0]
    return times[i] - 10 * u.min


@pytest.mark.parametrize("label, start", [("moonset", "2027-03-17T08:00"),
                                          ("moonrise", "2027-03-26T03:00")])
def test_continuous_across_moonrise_and_moonset(kpno, label, start):
    t0 = _crossing(kpno, start, 6, lambda sm: sm.moon_alt_deg)
    _, coarse = _fine(kpno, t0, 20, 8.0)
    _, fine = _fine(kpno, t0, 20, 1.0)
    moon_c = coarse.components_nl["moon"][0]
    moon_f = fine.components_nl["moon"][0]
    assert moon_f[0] * moon_f[-1] == 0 and max(moon_f[0], moon_f[-1]) > 0  # it did cross
    # a jump would make the 1-s rate ~8x the 8-s rate; a continuous curve keeps them equal
    assert _max_rate(moon_f, 1.0) < 1.3 * _max_rate(moon_c, 8.0)
    assert np.max(np.abs(np.diff(fine.total_sb[0]))) < 0.01  # mag per second


def test_continuous_at_the_end_of_twilight(kpno):
    t0 = _crossing(kpno, "2027-03-09T01:00", 3, lambda sm: sm.sun_alt_deg + 18.0)
    _, coarse = _fine(kpno, t0, 20, 8.0)
    _, fine = _fine(kpno, t0, 20, 1.0)
    twi_f = fine.components_nl["twilight"][0]
    assert twi_f[0] > 0 and twi_f[-1] == 0
    assert _max_rate(fine.total_nl[0], 1.0) < 1.3 * _max_rate(coarse.total_nl[0], 8.0)
    assert np.max(np.abs(np.diff(fine.total_sb[0]))) < 1e-3


def test_model_options(kpno):
    t = Time("2027-03-22T07:00")  # full Moon
    base = SkyModel("kpno", opposition_effect=False, moon_distance_correction=False)
    b0 = base.brightness(TARGET, t).components_nl["moon"]
    b1 = kpno.brightness(TARGET, t)
    assert b1.moon_phase_angle_deg[0] < 7
    ratio = b1.components_nl["moon"] / b0
    dist = kpno.sun_moon(t).moon_distance_km[0]
    expected = (1.35 - 0.05 * b1.moon_phase_angle_deg[0]) * (384_400 / dist) ** 2
    assert ratio[0, 0] == pytest.approx(expected, rel=1e-9)


def test_targets_with_coords_attribute(kpno):
    class Targets:
        coords = SkyCoord([150.0, 200.0] * u.deg, [20.0, 10.0] * u.deg)

    assert kpno.brightness(Targets(), "2027-03-15T06:00").shape == (2, 1)


def test_unknown_site():
    from skyaware_sched import InputError
    with pytest.raises(InputError, match="known sites"):
        SkyModel("atlantis")


# --- offline runs and the CLI ------------------------------------------------------------
def test_sky_model_runs_offline(no_network):
    b = SkyModel("maunakea").brightness(TARGET, "2027-03-15T10:00")
    assert np.isfinite(b.total_sb).all()


def test_sky_cli_text_and_json(no_network, capsys):
    args = ["sky", "--site", "kpno", "--time", "2027-03-15T06:00", "--ra", "150.0", "--dec", "20.0"]
    assert main(args) == 0
    text = capsys.readouterr().out
    for word in ("Sun", "Moon", "phase angle", "separation", "moon", "twilight", "zodiacal",
                 "airglow", "light_pollution", "solar-type total", "total"):
        assert word in text
    assert main(args + ["--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    b = SkyModel("kpno").brightness(TARGET, "2027-03-15T06:00")
    assert data["total_sb_vmag_arcsec2"] == pytest.approx(b.total_sb[0, 0])
    assert data["solar_sb_vmag_arcsec2"] == pytest.approx(b.solar_sb[0, 0])
    assert data["components"]["twilight"]["sb_vmag_arcsec2"] is None  # +inf -> null
    assert data["components"]["moon"]["solar_type"] is True
    assert data["moon"]["phase_angle_deg"] == pytest.approx(b.moon_phase_angle_deg[0])


def test_sky_cli_sexagesimal(capsys):
    a = ["sky", "--site", "kpno", "--time", "2027-03-15T06:00", "--json"]
    assert main(a + ["--ra", "10:00:00", "--dec", "+20:00:00"]) == 0
    sex = json.loads(capsys.readouterr().out)
    assert sex["target"]["ra_deg"] == pytest.approx(150.0)
    assert sex["target"]["dec_deg"] == pytest.approx(20.0)


@pytest.mark.parametrize("change, needle", [
    (["--site", "atlantis"], "known sites"), (["--ra", "400"], "--ra"),
    (["--dec", "-95"], "--dec"), (["--ra", "ten"], "--ra"), (["--time", "15/03/2027"], "--time")])
def test_sky_cli_bad_input_exits_2(capsys, change, needle):
    args = {"--site": "kpno", "--time": "2027-03-15T06:00", "--ra": "150", "--dec": "20"}
    args[change[0]] = change[1]
    argv = ["sky"] + [x for kv in args.items() for x in kv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_sky_cli_beyond_iers_warns_and_answers(capsys):
    argv = ["sky", "--site", "kpno", "--time", "2045-03-15T06:00", "--ra", "150", "--dec", "20",
            "--json"]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "warning" in captured.err and "IERS" in captured.err
    assert np.isfinite(json.loads(captured.out)["total_sb_vmag_arcsec2"])


def test_to_dataframe(kpno):
    times = Time("2027-03-17T04:00") + np.arange(3) * u.hour
    c = SkyCoord([150.0, 200.0] * u.deg, [20.0, 10.0] * u.deg)
    b = kpno.brightness(c, times)
    df = b.to_dataframe(names=["a", "b"])
    assert len(df) == 6 and list(df["target"][:3]) == ["a"] * 3
    np.testing.assert_allclose(df["total_sb"].to_numpy().reshape(2, 3), b.total_sb)
    np.testing.assert_allclose(df["moon_sb"].to_numpy().reshape(2, 3), b.components["moon"])
    assert df["time_utc"][4] == times[1].isot


def test_sky_cli_validity_notes():
    from skyaware_sched.cli.sky import validity_notes
    assert validity_notes(45.0, -30.0, 20.0, 1.4) == []
    assert any("below the horizon" in n for n in validity_notes(-5.0, -30.0, 20.0, 38.0))
    assert any("-5 deg" in n for n in validity_notes(45.0, -3.0, 20.0, 1.4))
    assert any("daytime" in n for n in validity_notes(45.0, 10.0, 20.0, 1.4))
    assert any("tapered" in n for n in validity_notes(45.0, -30.0, 0.5, 1.4))
    assert any("X = 3" in n for n in validity_notes(10.0, -10.0, 20.0, 5.0))


def test_chunked_evaluation_matches_single_pass(kpno, monkeypatch):
    import skyaware_sched.sky.model as model_module

    rng = np.random.default_rng(5)
    c = SkyCoord(rng.uniform(0, 360, 6) * u.deg, rng.uniform(-40, 80, 6) * u.deg)
    times = Time("2027-03-17T01:00") + np.linspace(0, 13, 50) * u.hour
    sm = kpno.sun_moon(times)
    whole = kpno.brightness(c, sunmoon=sm)
    monkeypatch.setattr(model_module, "MAX_POINTS_PER_CHUNK", 6 * 7)  # 7 times a chunk
    parts = kpno.brightness(c, sunmoon=sm)
    assert parts.shape == whole.shape == (6, 50)
    for name in ("total_sb", "solar_sb", "moon_sep_deg", "airmass", "moon_alt_deg"):
        np.testing.assert_array_equal(getattr(parts, name), getattr(whole, name))
    for name in COMPONENTS:
        np.testing.assert_array_equal(parts.components[name], whole.components[name])
    assert parts.times[-1] == times[-1]
    sub = sm.subset(slice(10, 20))
    assert len(sub) == 10 and sub.moon_alt_deg[0] == sm.moon_alt_deg[10]
