"""The package configures astropy for offline use and runs with the network blocked."""
import socket

import pytest
from astropy.time import Time
from astropy.utils import iers

import skyaware_sched  # noqa: F401
from skyaware_sched.cli import main
from skyaware_sched.times import parse_time
from skyaware_sched import InputError


def test_offline_configuration():
    assert iers.conf.auto_download is False
    assert iers.conf.auto_max_age is None
    from astropy.utils.data import conf
    assert conf.allow_internet is False


def test_network_guard_blocks(no_network):
    with pytest.raises(Exception):
        socket.create_connection(("127.0.0.1", 9))


def test_sites_cli_offline(no_network, capsys):
    assert main(["sites", "--json"]) == 0


def test_ut1_far_future_warns_not_raises(no_network):
    # beyond the IERS predictions: a warning, and still a result
    t = Time("2045-06-01T00:00:00", scale="utc")
    with pytest.warns(Warning):
        _ = t.ut1


def test_parse_time():
    assert parse_time("2027-03-15T06:00").isot.startswith("2027-03-15T06:00:00")
    assert parse_time("2027-03-15T06:00-07:00").isot.startswith("2027-03-15T13:00:00")
    assert parse_time(2461480.5).jd == pytest.approx(2461480.5)
    with pytest.raises(InputError) as exc:
        parse_time("15/03/2027 6am", field="--time")
    assert exc.value.field == "--time"
