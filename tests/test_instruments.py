"""Instrument files: the packaged ones load and are consistent; bad ones are refused
naming the file and the field."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from skyaware_sched.cli import main
from skyaware_sched.errors import InputError
from skyaware_sched.instruments import instrument_ids, load_instrument

NEID_TOML = Path(__file__).resolve().parents[1] / "skyaware_sched" / "instruments" / "neid-hr.toml"


def test_packaged_instruments_load():
    ids = instrument_ids()
    assert "neid-hr" in ids
    for i in ids:
        inst = load_instrument(i)
        assert inst.id == i
        assert "none" in inst.supported_methods
        # every number carries a source
        for key in ("resolving_power", "fibre_size_arcsec", "read_noise_e", "throughput", "exptime_s"):
            assert inst.source(key), (i, key)


def test_neid_hr_is_the_papers_setup():
    inst = load_instrument()  # default
    assert inst.id == "neid-hr"
    assert inst.resolving_power == 100000 and inst.pixels_per_resolution == 5
    assert (inst.wave_min_A, inst.wave_max_A, inst.n_orders) == (3800, 6800, 68)
    assert inst.read_noise_e == 4 and inst.read_noise_var == 80
    assert inst.exptime_s == 1200 and inst.site == "kpno"
    assert inst.fibre_shape == "octagon" and inst.fibre_size_arcsec == 0.92
    assert inst.sky_fibre_separation_arcsec == 22
    assert inst.bundle is not None and inst.bundle.n_bundles == 3 and inst.bundle.diameter_arcsec == 6.3
    assert inst.supported_methods == ("none", "ccf_subtraction", "model_subtraction", "broadband")


def _write(tmp_path, text):
    p = tmp_path / "my.toml"
    p.write_text(text)
    return p


def test_user_file_loads(tmp_path):
    p = _write(tmp_path, NEID_TOML.read_text().replace('id = "neid-hr"', 'id = "mine"'))
    inst = load_instrument(str(p))
    assert inst.id == "mine" and inst.path == str(p)


@pytest.mark.parametrize("old,new,field", [
    ("resolving_power = 100000.0", "resolving_power = -5.0", "resolving_power"),
    ("n_orders = 68", 'n_orders = "many"', "n_orders"),
    ('fibre_shape = "octagon"', 'fibre_shape = "star"', "fibre_shape"),
    ('site = "kpno"', 'site = "mars"', "site"),
    ("exptime_s = 1200.0", "exptime_s = 1200.0\nexposure = 3", "exposure"),
    ("read_noise_e = 4.0\n", "", "read_noise_e"),
    ("diameter_arcsec = 6.3", "diameter_arcsec = 0.0", "bundle.diameter_arcsec"),
])
def test_bad_files_name_file_and_field(tmp_path, old, new, field):
    text = NEID_TOML.read_text()
    assert old in text
    p = _write(tmp_path, text.replace(old, new))
    with pytest.raises(InputError) as err:
        load_instrument(str(p))
    assert err.value.field == field
    assert err.value.file == str(p)


def test_unparsable_and_unknown(tmp_path):
    p = _write(tmp_path, "id = [unclosed")
    with pytest.raises(InputError) as err:
        load_instrument(str(p))
    assert err.value.file == str(p)
    with pytest.raises(InputError):
        load_instrument("no-such-instrument")


def test_cli_instruments(capsys):
    assert main(["instruments"]) == 0
    out = capsys.readouterr().out
    assert "neid-hr" in out
    assert main(["instruments", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert any(d["id"] == "neid-hr" for d in data)
    assert main(["instruments", "nope"]) == 2
